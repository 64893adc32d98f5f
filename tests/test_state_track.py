"""The state track (``--obs state``): the one trainer on the env's state vector.

The encoder's shapes and its history reset at an episode start on a hand-built sequence, the
non-siamese networks, a 2-round run of every method, the evaluation set and report on it, SB3
SAC from the state, the refusals at parse time, and old configs still loading.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

import regq_envs  # noqa: F401
from regq_agent.networks import Actor, Critic, CriticEnsemble
from regq_agent.racing.compat import check_compatible
from regq_agent.racing.config import STATE_DIM, RacingConfig, from_dict
from regq_agent.racing.config_cli import parse_config
from regq_agent.racing.encoders import StateEncoder, feature_stream, make_actor, make_encoder
from regq_agent.racing.presets import PRESETS, STATE_DEFAULTS
from regq_agent.run import main
from tests.conftest import TINY

#: TINY on the state track, one epoch: two test rounds.
STATE_TINY = TINY.replace(obs="state", epochs=1)


@pytest.mark.parametrize("control", ["steer", "steer_pedals"])
def test_the_state_width_is_the_envs_state_vector(control):
    env = gym.make("RegQRacing-v1", obs_type="state", control=control)
    assert env.observation_space.shape == (STATE_DIM,)
    cfg = STATE_TINY.replace(control=control)
    assert cfg.feature_width == STATE_DIM
    assert make_encoder(cfg).feature_dim == cfg.feature_width
    k3 = cfg.replace(state_history=3, state_history_actions=True)
    assert k3.feature_width == 3 * (STATE_DIM + cfg.action_dim)
    assert make_encoder(k3).feature_dim == k3.feature_width


def test_history_shapes_and_its_reset_at_an_episode_start():
    enc = StateEncoder(state_dim=2, action_dim=1, history=3, with_actions=True)
    assert enc.feature_dim == 3 * (2 + 1) and enc.state_dict() == {}
    # two episodes laid end to end: states s_t = (t, -t), executed actions a_t = t / 10
    states = np.array([[t, -t] for t in (0, 1, 2, 3, 10, 11)], dtype=np.float32)
    actions = np.array([[t / 10] for t in (0, 1, 2, 3, 10, 11)], dtype=np.float32)
    is_first = np.array([1, 0, 0, 0, 1, 0], dtype=bool)
    feats = enc.encode_sequence(states, actions, is_first)
    assert feats.shape == (6, 9) and feats.dtype == torch.float32
    # row 3: states 3, 2, 1 newest first, then the actions before them, a_2, a_1, a_0
    np.testing.assert_allclose(feats[3].numpy(), [3, -3, 2, -2, 1, -1, 0.2, 0.1, 0.0])
    # row 4 starts an episode: its own state three times, zero actions (nothing of episode 1)
    np.testing.assert_allclose(feats[4].numpy(), [10, -10] * 3 + [0, 0, 0])
    np.testing.assert_allclose(feats[5].numpy(), [11, -11, 10, -10, 10, -10, 1.0, 0, 0])
    # the stream that drives the episodes gives the same features, step by step
    for start, end in ((0, 4), (4, 6)):
        stream = enc.stream()
        got = [stream.begin(states[start:start + 1])]
        got += [stream.advance(states[t:t + 1], actions[t - 1:t]) for t in range(start + 1, end)]
        torch.testing.assert_close(torch.cat(got), feats[start:end])


def test_one_state_is_the_features_and_a_batch_keeps_its_rows_apart():
    enc = StateEncoder(state_dim=3, action_dim=2, history=2)
    stream = feature_stream(enc)
    first = stream.begin(np.arange(6, dtype=np.float32).reshape(2, 3))
    assert first.shape == (2, 6)
    nxt = stream.advance(np.full((2, 3), 9.0), np.zeros((2, 2)))
    np.testing.assert_allclose(nxt.numpy(), [[9, 9, 9, 0, 1, 2], [9, 9, 9, 3, 4, 5]])
    plain = StateEncoder(state_dim=3, action_dim=1)
    np.testing.assert_allclose(plain.features(np.ones((4, 3))).numpy(), np.ones((4, 3)))


def test_non_siamese_networks_read_the_current_features_alone():
    torch.manual_seed(0)
    actor = Actor(5, 2, (8, 8), siamese=False, layer_norm=True)
    critic = Critic(5, 2, (8,), siamese=False)
    assert actor.net[0].in_features == 5 and critic.net[0].in_features == 5 + 2
    assert any(isinstance(m, torch.nn.LayerNorm) for m in actor.net)
    f, p, a, pa = torch.randn(4, 5), torch.randn(4, 5), torch.rand(4, 2), torch.rand(4, 2)
    torch.testing.assert_close(actor(f, p), actor(f, torch.zeros_like(p)))
    torch.testing.assert_close(critic(f, p, a, pa), critic(f, f, a, torch.zeros_like(pa)))
    ens = CriticEnsemble([critic, Critic(5, 2, (8,), siamese=False)])
    for net in (critic, ens):  # the one-FC1-pass route agrees with forward
        torch.testing.assert_close(net.q_from_state(net.encode_state(f, p, pa), a),
                                   net(f, p, a, pa))


def test_the_state_actor_follows_its_config():
    cfg = PRESETS["state"]
    actor = make_actor(cfg)
    assert not actor.siamese and actor.hidden == STATE_DEFAULTS["actor_hidden"]
    assert actor.net[0].in_features == STATE_DIM


@pytest.mark.parametrize("method", ["regq", "dagger", "td3bc", "qfilter", "ibrl", "residual",
                                    "sac"])
def test_each_method_runs_two_rounds_on_the_state(tmp_path, method):
    from regq_agent.racing.greedy import train

    out = tmp_path / "run"
    summary = train(STATE_TINY.replace(method=method), out)
    assert summary["epochs_tested"] == 2
    ck = torch.load(out / "checkpoint.pt", weights_only=False)
    assert ck["featnet"] == {}  # no feature network
    assert ck["state"]["stage_info"]["features"] == {"skipped": "obs state: no feature network"}
    assert ck["buffer"]["feat"].dtype == torch.float32
    assert ck["buffer"]["feat"].shape[1] == STATE_DIM
    assert (out / "report.html").is_file()


def test_pedals_history_and_a_graded_reference_with_evaluation_and_videos(tmp_path):
    from regq_agent.racing.greedy import train

    cfg = STATE_TINY.replace(control="steer_pedals", reference="novice", state_history=2,
                             state_history_actions=True, eval_episodes=1, report_videos=True,
                             l_testing_episodes=10, dataset_in_replay=True)
    out = tmp_path / "run"
    train(cfg, out)
    evaluation = json.loads((out / "evaluation.json").read_text())
    assert len(evaluation["returns"]["actor"]) == 1
    assert (out / "report" / "best.mp4").stat().st_size > 0
    ck = torch.load(out / "checkpoint.pt", weights_only=False)
    assert ck["buffer"]["feat"].shape[1] == 2 * (STATE_DIM + 2)


def test_sac_from_the_state_vector(tmp_path):
    pytest.importorskip("stable_baselines3")
    from regq_agent.racing.data import make_env
    from regq_agent.racing.sac import SacSettings, evaluate_sac, train_sac

    cfg = STATE_TINY.replace(l_testing_episodes=20)
    settings = SacSettings(samples=60, eval_every=60, eval_episodes=1, learning_starts=20,
                           batch_size=8, threads=1)
    summary = train_sac(lambda: make_env(cfg), tmp_path / "sac", settings, {"obs": "state"})
    assert summary["samples"] == 60
    result = evaluate_sac(tmp_path / "sac", cfg, 1, 0, 20, None, 1, reps=10)
    assert "state" in result["notes"][0]


def test_the_sac_command_refuses_an_unknown_observation(capsys):
    assert _exit_code(["sac", "--obs", "depth"]) == 2
    assert capsys.readouterr().err.startswith("regq: error: argument --obs")


def _exit_code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.mark.parametrize(("argv", "message"), [
    (["--obs", "rgb"], "obs must be one of pixels, state, got 'rgb'"),
    (["--obs", "state", "--dataset-id", "x"], "obs 'state' has no dataset_id"),
    (["--obs", "state", "--backbone-weights", "w.pt"], "obs 'state' has no backbone_weights"),
    (["--state-history", "2"], "state_history and state_history_actions need obs 'state'"),
    (["--obs", "state", "--state-history", "0"], "state_history must be an int >= 1"),
])
def test_bad_observation_options_are_one_line_and_exit_2(tmp_path, capsys, argv, message):
    out = tmp_path / "never"
    assert main(["racing", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("regq: error:") and message in err
    assert not out.exists()


def test_obs_state_on_a_pixel_preset_brings_the_state_widths_unless_typed():
    cfg = parse_config(["--obs", "state"])
    assert cfg.obs == "state" and cfg.actor_hidden == STATE_DEFAULTS["actor_hidden"]
    assert cfg.critic_hidden == STATE_DEFAULTS["critic_hidden"]
    typed = parse_config(["--obs", "state", "--critic-hidden", "32", "32"])
    assert typed.critic_hidden == (32, 32) and typed.actor_hidden == (256, 256)
    assert parse_config(["--preset", "state"]) == PRESETS["state"]
    assert parse_config([]).obs == "pixels"


def test_configs_saved_before_the_state_track_still_load_and_resume():
    saved = sorted(Path("results").glob("*/config.json"))
    assert saved, "no saved run configs to check"
    for path in saved[:5]:
        data = json.loads(path.read_text())
        data.pop("obs", None)
        cfg = from_dict(data)
        assert cfg.obs == "pixels" and cfg.feature_width == cfg.feature_dim
        check_compatible(cfg, from_dict(data), path, same_run=True)
    with pytest.raises(ValueError, match="differs in obs"):
        check_compatible(RacingConfig(), RacingConfig(obs="state"), "x", same_run=False)


def test_state_trials_of_the_matrix_have_cells_of_their_own(tmp_path):
    from regq_agent.experiments.matrix import cell_dir

    assert cell_dir(tmp_path, "novice", "steer_pedals") == tmp_path / "novice-steer_pedals"
    assert (cell_dir(tmp_path, "novice", "steer_pedals", "state")
            == tmp_path / "novice-steer_pedals-state")
