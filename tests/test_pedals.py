"""``--control steer_pedals``: a 2-d action [steer, pedal] through the whole racing agent."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
import torch

from regq_agent.checkpoint import load_checkpoint
from regq_agent.cli import UsageError
from regq_agent.losses import (
    boundary_actions,
    boundary_loss,
    boundary_samples_loss,
    critic_td_loss,
    per_dimension_boundary_actions,
    td_target,
)
from regq_agent.networks import Actor, Critic
from regq_agent.racing import greedy
from regq_agent.racing.compat import check_compatible
from regq_agent.racing.config import RacingConfig, to_dict
from regq_agent.racing.config_cli import from_json, parse_config, to_json
from regq_agent.racing.data import (
    action_noise,
    make_env,
    per_dimension_stats,
    run_env_kwargs,
    steering_noise,
)
from regq_agent.racing.diagnostics import (
    CURVE_ACTIONS,
    DIAGNOSTIC_COLUMNS,
    TRAINING_COLUMNS,
    diagnostic_columns,
    epoch_diagnostics,
    q_curves,
)
from regq_agent.racing.presets import PRESETS
from regq_agent.racing.replay import FeatureReplayBuffer
from tests.conftest import TINY

PEDALS = TINY.replace(control="steer_pedals")
F = 6


# ---------------------------------------------------------------------------------- config
def test_the_defaults_are_the_paper_s_steering_with_the_bot():
    for cfg in PRESETS.values():
        assert (cfg.control, cfg.reference, cfg.boundary_mode) == ("steer", "bot", "corners")
        assert cfg.action_dim == 1 and cfg.action_names == ("steer",)
    assert PEDALS.action_dim == 2 and PEDALS.action_names == ("steer", "pedal")


def test_a_config_json_written_before_these_fields_still_loads_with_their_defaults():
    old = to_dict(PRESETS["cpu"])
    for name in ("env_id", "control", "reference", "boundary_mode", "dataset_pedal_noise"):
        del old[name]
    assert from_json(json.dumps(old)) == PRESETS["cpu"]
    cfg = PEDALS.replace(reference="novice", env_id="RegQRacing-v1",
                         boundary_mode="per_dimension", dataset_pedal_noise=0.1)
    assert from_json(to_json(cfg)) == cfg


def test_a_checkpoint_of_another_control_reference_or_env_is_refused_but_boundary_mode_may_vary():
    base = PRESETS["cpu"]
    for change in ({"control": "steer_pedals"}, {"reference": "cautious"},
                   {"env_id": "RegQRacing-v1"}, {"dataset_pedal_noise": 0.1}):
        name = next(iter(change))
        with pytest.raises(UsageError, match=name):
            check_compatible(base.replace(**change), base, "ck", same_run=False)
    check_compatible(base.replace(boundary_mode="off"), base, "ck", same_run=False)
    with pytest.raises(UsageError, match="boundary_mode"):
        check_compatible(base.replace(boundary_mode="off"), base, "ck", same_run=True)


@pytest.mark.parametrize("changes, needle", [
    ({"control": "throttle"}, "control must be one of steer, steer_pedals"),
    ({"reference": "expert"}, "reference must be one of bot, cautious, novice"),
    ({"env_id": "RegQRacing-v9"}, "env_id must be one of RegQRacing-v0, RegQRacing-v1"),
    ({"boundary_mode": "edges"}, "boundary_mode must be one of corners, per_dimension, off"),
    ({"dataset_pedal_noise": -0.1}, "dataset_pedal_noise must be >= 0"),
])
def test_bad_values_are_refused_by_name(changes, needle):
    with pytest.raises(ValueError, match=needle):
        RacingConfig(**changes)


@pytest.mark.parametrize("argv, needle", [
    (["--control", "bogus"], "control must be one of steer, steer_pedals, got 'bogus'"),
    (["--reference", "bogus"], "reference must be one of bot, cautious, novice"),
    (["--env-id", "RegQRacing-v7"], "env_id must be one of"),
    (["--boundary-mode", "bogus"], "boundary_mode must be one of"),
])
def test_a_bad_control_reference_env_or_boundary_mode_is_one_line_and_exit_2(argv, needle,
                                                                           capsys, tmp_path,
                                                                           monkeypatch):
    from regq_agent.run import main

    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("regq: error: ") and needle in lines[0]
    assert not (tmp_path / "runs").exists()  # refused before anything ran


def test_the_cli_takes_the_new_fields():
    cfg = parse_config(["--control", "steer_pedals", "--reference", "cautious",
                        "--env-id", "RegQRacing-v1", "--boundary-mode", "per_dimension"])
    assert (cfg.control, cfg.reference, cfg.env_id, cfg.boundary_mode) == (
        "steer_pedals", "cautious", "RegQRacing-v1", "per_dimension")


# ---------------------------------------------------------------------------------- env
def test_a_default_run_builds_the_env_it_always_built():
    assert run_env_kwargs(TINY) == {"track": "default", "obs_size": 32, "steer_range": 1.0,
                                    "bot_steer_limit": 0.25}
    env = make_env(TINY)
    assert "control" not in env.spec.kwargs and "reference" not in env.spec.kwargs
    assert env.spec.id == "RegQRacing-v1" and env.action_space.shape == (1,)  # smoke's id
    assert run_env_kwargs(TINY.replace(reference="novice"))["reference"] == "novice"
    pedals = make_env(PEDALS)
    assert pedals.spec.kwargs["control"] == "steer_pedals"
    assert pedals.action_space.shape == (2,)
    _, info = pedals.reset(seed=0)
    assert info["reference_action"].shape == (2,)


# ---------------------------------------------------------------------------------- networks
def test_a_two_dimensional_run_has_a_2d_head_actor_critic_and_replay(tmp_path):
    run = greedy.Run(PEDALS, tmp_path)
    assert run.net.head.out_features == 2
    assert run.actor.action_dim == run.critic.action_dim == run.buffer.action_dim == 2
    fd = PEDALS.feature_dim
    assert run.critic.net[0].in_features == 2 * fd + 2 * 2  # both frames, a_t and a_{t-1}
    feat = torch.zeros(3, fd)
    assert run.actor(feat, feat).shape == (3, 2)
    assert run.critic(feat, feat, torch.zeros(3, 2), torch.zeros(3, 2)).shape == (3,)
    # the paper's widths: 2 * 1001 + 2 * 2 critic inputs
    assert Critic(1001, 2, (4,)).net[0].in_features == 2006


def test_a_steering_run_builds_the_same_networks_as_before(tmp_path):
    from regq_agent.racing.features import FeatureNet

    torch.manual_seed(TINY.seed)
    run = greedy.Run(TINY, tmp_path)
    torch.manual_seed(TINY.seed)  # Run.__init__'s construction order, with d = 1 written out
    net = FeatureNet(1, input_size=TINY.feature_input_size, feature_dim=TINY.feature_dim)
    actor = Actor(TINY.feature_dim, 1, TINY.actor_hidden)
    critic = Critic(TINY.feature_dim, 1, TINY.critic_hidden)
    for mine, theirs in ((run.net, net), (run.actor, actor), (run.critic, critic)):
        for p, q in zip(mine.parameters(), theirs.parameters(), strict=True):
            assert torch.equal(p, q)


# ---------------------------------------------------------------------------------- boundary
def test_boundary_samples_for_two_dimensions_by_hand():
    action = torch.tensor([[0.25, -0.5], [0.0, 0.75]])
    low, high = boundary_actions(action)  # the paper's corners
    assert low.tolist() == [[-1, -1], [-1, -1]] and high.tolist() == [[1, 1], [1, 1]]
    edges = per_dimension_boundary_actions(action)
    assert edges.shape == (4, 2, 2)
    assert edges.tolist() == [
        [[-1.0, -0.5], [-1.0, 0.75]], [[1.0, -0.5], [1.0, 0.75]],  # steer at -1, +1
        [[0.25, -1.0], [0.0, -1.0]], [[0.25, 1.0], [0.0, 1.0]],  # pedal at -1, +1
    ]
    one = torch.tensor([[0.3], [-0.4]])
    torch.testing.assert_close(per_dimension_boundary_actions(one),
                               torch.stack(boundary_actions(one)))
    q = torch.tensor([[1.0, 3.0], [2.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    # (1 + 9) / 2 + (4 + 0) / 2 + 0 + (1 + 1) / 2
    assert boundary_samples_loss(q).item() == pytest.approx(5.0 + 2.0 + 0.0 + 1.0)
    assert boundary_samples_loss(q[:2]).item() == pytest.approx(boundary_loss(q[0], q[1]).item())


def _buffer(d: int = 2) -> FeatureReplayBuffer:
    gen = torch.Generator().manual_seed(1)
    buf = FeatureReplayBuffer(200, F, d)
    for _ in range(3):
        buf.add_episode(torch.randn(21, F, generator=gen), torch.rand(20, d, generator=gen) - 0.5,
                        torch.rand(20, d, generator=gen) * 0.5, torch.rand(20, generator=gen))
    return buf


@pytest.mark.parametrize("mode", ["corners", "per_dimension", "off"])
def test_the_critic_loss_has_the_boundary_samples_its_mode_names(mode):
    cfg = PRESETS["smoke"].replace(feature_dim=F, batch_size=16, n_gd_update_critic=1,
                                   critic_hidden=(8,), boundary_mode=mode)
    torch.manual_seed(0)
    actor, critic = Actor(F, 2, (8,)), Critic(F, 2, (8,))
    buf = _buffer()
    opt = torch.optim.SGD(critic.parameters(), lr=0.0)
    reported = greedy.update_critic(cfg, critic, actor, buf, opt, torch.Generator().manual_seed(5))
    b = buf.sample(cfg.batch_size, torch.Generator().manual_seed(5))
    with torch.no_grad():
        target = td_target(b.reward, critic(b.next_feat, b.next_prev_feat,
                                            actor(b.next_feat, b.next_prev_feat),
                                            b.next_prev_action), cfg.gamma)
        loss = critic_td_loss(critic(b.feat, b.prev_feat, b.action, b.prev_action), target)
        edges = {"corners": torch.stack(boundary_actions(b.action)),
                 "per_dimension": per_dimension_boundary_actions(b.action)}.get(mode)
        if edges is not None:
            loss = loss + boundary_samples_loss(torch.stack(
                [critic(b.feat, b.prev_feat, a, b.prev_action) for a in edges]))
    assert reported == pytest.approx(float(loss), rel=1e-5)


# ---------------------------------------------------------------------------------- data
def test_steering_noise_stays_on_the_steering_and_pedal_noise_is_its_own_column():
    one = action_noise(np.random.default_rng(3), 50, 1, 0.04, 0.3, 1.0)
    np.testing.assert_array_equal(one, steering_noise(np.random.default_rng(3), 50, 1, 0.04, 1.0))
    quiet = action_noise(np.random.default_rng(3), 50, 2, 0.04, 0.0, 1.0)
    np.testing.assert_array_equal(quiet[:, :1], one)
    assert not quiet[:, 1].any()
    noisy = action_noise(np.random.default_rng(3), 50, 2, 0.04, 0.3, 1.0)
    np.testing.assert_array_equal(noisy[:, :1], one)
    assert noisy[:, 1].std() > 0.05


def test_the_pedal_dataset_has_2d_labels_and_its_pedal_noise():
    data = greedy.collect_dataset(PEDALS.replace(dataset_size=30))
    assert data["labels"].shape == data["actions"].shape == (30, 2)
    np.testing.assert_array_equal(data["actions"][:, 1], data["labels"][:, 1])  # no pedal noise
    noisy = greedy.collect_dataset(PEDALS.replace(dataset_size=30, dataset_pedal_noise=0.2))
    assert np.any(noisy["actions"][:, 1] != noisy["labels"][:, 1])
    # the steering noise is the same stream either way
    np.testing.assert_array_equal(noisy["actions"][0, 0], data["actions"][0, 0])


def test_minari_datasets_must_be_recorded_with_the_run_s_control(tmp_path, monkeypatch):
    pytest.importorskip("minari")
    pytest.importorskip("jax")
    from regq_envs.dataset import DatasetError, record

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    kwargs = run_env_kwargs(TINY)
    record(TINY.env_id, 1, "regq/pedals-v0", max_steps=6,
           env_kwargs={**kwargs, "control": "steer_pedals"})
    record(TINY.env_id, 1, "regq/steer-v0", max_steps=6, env_kwargs=kwargs)
    data = greedy.collect_dataset(PEDALS.replace(dataset_id="regq/pedals-v0"))
    assert data["labels"].shape == data["actions"].shape == (6, 2)
    assert greedy.collect_dataset(TINY.replace(dataset_id="regq/steer-v0"))["labels"].shape == (
        6, 1)
    with pytest.raises(DatasetError, match="recorded with control 'steer_pedals', this run has "
                                           "--control steer"):
        greedy.collect_dataset(TINY.replace(dataset_id="regq/pedals-v0"))
    with pytest.raises(DatasetError, match="recorded with control 'steer', this run has "
                                           "--control steer_pedals"):
        greedy.collect_dataset(PEDALS.replace(dataset_id="regq/steer-v0"))
    # a v0 run on purpose: a dataset of the other id is refused, naming both
    with pytest.raises(DatasetError, match="recorded on RegQRacing-v1, this run's env is "
                                           "RegQRacing-v0"):
        greedy.collect_dataset(TINY.replace(dataset_id="regq/steer-v0", env_id="RegQRacing-v0"))


# ---------------------------------------------------------------------------------- diagnostics
def test_per_dimension_stats_by_hand():
    a = np.array([[[0.5, -0.2]], [[-0.1, 0.4]]], dtype=np.float32)  # (steps 2, N 1, d 2)
    r = np.array([[[0.3, 0.2]], [[-0.1, -0.4]]], dtype=np.float32)
    s = per_dimension_stats(a, r, ("steer", "pedal"))
    assert s["mean_abs_action_steer"] == pytest.approx(0.3)
    assert s["mean_abs_ref_pedal"] == pytest.approx(0.3)
    assert s["mean_abs_diff_steer"] == pytest.approx(0.1)
    assert s["mean_abs_diff_pedal"] == pytest.approx(0.6)
    assert per_dimension_stats(a[..., :1], r[..., :1], ("steer",)) == {}


def test_two_dimensions_add_diagnostic_columns_and_q_curves_per_dimension():
    assert diagnostic_columns(("steer",)) == DIAGNOSTIC_COLUMNS
    cols = diagnostic_columns(("steer", "pedal"))
    assert cols[:len(DIAGNOSTIC_COLUMNS)] == DIAGNOSTIC_COLUMNS
    assert {"dq_da_pedal", "abs_dq_da_steer", "mean_abs_diff_pedal"} <= set(cols)
    torch.manual_seed(0)
    actor, critic = Actor(F, 2, (8,)), Critic(F, 2, (8,))
    b = _buffer().sample(32, torch.Generator().manual_seed(0))
    row = epoch_diagnostics(b, actor, critic, gamma=0.9, reward_scale=1.0, alpha=0.0,
                            weight=lambda q: q, distance=lambda p, r: (p - r).pow(2).sum(1),
                            dataset_loss7=0.0, names=("steer", "pedal"))
    a = actor(b.feat, b.prev_feat).detach().requires_grad_(True)
    critic(b.feat, b.prev_feat, a, b.prev_action).sum().backward()  # each row's dQ/da
    assert row["dq_da_pedal"] == pytest.approx(float(a.grad[:, 1].mean()), rel=1e-5)
    assert row["abs_dq_da_steer"] == pytest.approx(float(a.grad[:, 0].abs().mean()), rel=1e-5)
    states = {"feat": b.feat[:2], "prev_feat": b.prev_feat[:2],
              "prev_action": b.prev_action[:2], "ref_action": b.ref_action[:2]}
    rows = q_curves(critic, actor, states)
    assert len(rows) == 2 * 2 * len(CURVE_ACTIONS)
    pi = actor(states["feat"], states["prev_feat"]).detach()
    pedal_sweep = [r for r in rows if r["dim"] == 1 and r["state"] == 0]
    held = pi[:1].repeat(len(CURVE_ACTIONS), 1)
    held[:, 1] = CURVE_ACTIONS  # the steering held at the actor's
    m = len(held)
    q = critic(states["feat"][:1].repeat(m, 1), states["prev_feat"][:1].repeat(m, 1), held,
               states["prev_action"][:1].repeat(m, 1)).detach()
    assert [r["q"] for r in pedal_sweep] == pytest.approx(q.tolist())
    assert pedal_sweep[0]["actor_action"] == pytest.approx(float(pi[0, 1]))


# ---------------------------------------------------------------------------------- runs
@pytest.mark.parametrize("method", [
    pytest.param("regq", marks=pytest.mark.slow), pytest.param("dagger", marks=pytest.mark.slow),
    pytest.param("td3bc", marks=pytest.mark.slow), pytest.param("qfilter", marks=pytest.mark.slow),
    pytest.param("ibrl", marks=pytest.mark.slow)])
def test_a_two_epoch_pedals_run_works_for_every_method(tmp_path, method):
    cfg = PEDALS.replace(method=method, boundary_mode="per_dimension" if method == "regq"
                         else "corners")
    out = tmp_path / "run"
    summary = greedy.train(cfg, out)
    assert summary["epochs_tested"] == cfg.epochs + 1
    with (out / "diagnostics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == list(diagnostic_columns(("steer", "pedal")))
    for r in rows:
        for col in ("mean_abs_action_pedal", "mean_abs_diff_steer", "dq_da_pedal"):
            assert math.isfinite(float(r[col])), (col, r)
        for col in TRAINING_COLUMNS:
            if r["epoch"] != str(cfg.epochs) and not (method == "dagger" and col == "critic_loss"):
                assert math.isfinite(float(r[col])), (col, r)
    with (out / "critic_q.csv").open() as f:
        curves = list(csv.DictReader(f))
    assert {c["dim"] for c in curves} == {"0", "1"}
    assert len(curves) == (cfg.epochs + 1) * 2 * 4 * len(CURVE_ACTIONS)
    assert (out / "critic_q.png").stat().st_size > 0
    assert load_checkpoint(out / "checkpoint.pt")["buffer"]["action_dim"] == 2
    from regq_agent.racing.actors import load_policy

    _, _, actor, _ = load_policy(out)
    assert actor.action_dim == 2
