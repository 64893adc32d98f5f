"""Method ``sac``: SAC from scratch inside the racing trainer (state track).

The squashed Gaussian's log-density against torch.distributions, the soft target, actor and
temperature losses against hand-computed values, the recipe, one update step's target
critics, a 2-round run (no pretraining, a draw from the policy while collecting, the
temperature checkpointed), a killed run resuming to the same weights, and the refusal on
pixels.
"""

from __future__ import annotations

import copy

import pytest
import torch
from torch.distributions import Normal, TanhTransform, TransformedDistribution

from regq_agent.checkpoint import load_checkpoint
from regq_agent.peers import RECIPES, recipe
from regq_agent.racing.actors import load_actor
from regq_agent.racing.encoders import make_actor
from regq_agent.racing.replay import FeatureReplayBuffer
from regq_agent.racing.updates import Targets, make_critic, update_sac
from regq_agent.run import main
from regq_agent.sac import (
    GaussianActor,
    Temperature,
    is_gaussian_state,
    sac_actor_loss,
    sac_target,
    squashed_log_prob,
    temperature_loss,
)
from tests.conftest import TINY, killed_and_resumed

SAC_TINY = TINY.replace(obs="state", method="sac", epochs=1, control="steer_pedals")


def test_the_squashed_log_density_is_torchs_tanh_gaussian():
    torch.manual_seed(0)  # float64: torch inverts tanh, which loses float32 digits near +-1
    mu, log_std = torch.randn(6, 2).double(), torch.randn(6, 2).double().clamp(-1, 1)
    eps = torch.randn(6, 2).double()
    u = mu + log_std.exp() * eps
    dist = TransformedDistribution(Normal(mu, log_std.exp()), TanhTransform())
    expected = dist.log_prob(torch.tanh(u)).sum(-1)
    assert torch.allclose(squashed_log_prob(u, eps, log_std), expected, atol=1e-6)


def test_a_draw_at_zero_noise_is_the_deterministic_action():
    torch.manual_seed(0)
    actor = GaussianActor(5, 2, (8, 8))
    x = torch.randn(4, 5)
    a, logp = actor.sample(x, x, torch.zeros(4, 2))
    assert torch.equal(a, actor(x, x)) and logp.shape == (4,)
    eps = torch.randn(4, 2)
    assert torch.equal(actor.act(x, x, eps), actor.sample(x, x, eps)[0])
    assert actor(x, x).abs().max() < 1
    with pytest.raises(ValueError, match="eps must have shape"):
        actor.sample(x, x, torch.zeros(4, 3))


def test_the_soft_target_and_the_losses_by_hand():
    r, q_next, logp = torch.tensor([1.0, 1.0]), torch.tensor([2.0, 2.0]), torch.tensor([0.5, 0.5])
    y = sac_target(r, q_next, logp, 0.2, 0.9, torch.tensor([False, True]))
    assert torch.allclose(y, torch.tensor([1 + 0.9 * (2 - 0.2 * 0.5), 1.0]))
    q_pi, lp = torch.tensor([3.0, 1.0]), torch.tensor([-1.0, 1.0])
    assert sac_actor_loss(q_pi, lp, 0.5).item() == pytest.approx(((-0.5 - 3) + (0.5 - 1)) / 2)
    temp = Temperature(1.0)
    # log pi = 3 at a target entropy of -2: the entropy (-3) is below the target
    temperature_loss(temp.log_alpha, torch.tensor([3.0]), -2.0).backward()
    assert temp.log_alpha.grad.item() == pytest.approx(-1.0)  # descent raises alpha
    with pytest.raises(ValueError, match="temperature must be > 0"):
        Temperature(0.0)


def test_sacs_recipe_is_stable_baselines3s_defaults():
    rec = RECIPES["sac"]
    assert (rec.ensemble, rec.target, rec.tau, rec.actor_q) == (2, "min_pair", 0.005, "min")
    assert (rec.stochastic, rec.lr, rec.gamma, rec.updates_per_sample) == (True, 3e-4, 0.99, 1.0)
    assert not rec.boundary and rec.policy_noise == 0 and rec.explore_std == 0
    assert recipe("sac", "shared") == rec  # no shared-critic variant


def _filled_buffer(cfg, n: int = 40) -> FeatureReplayBuffer:
    buf = FeatureReplayBuffer(100, cfg.feature_width, cfg.action_dim, torch.float32)
    gen = torch.Generator().manual_seed(1)
    feats = torch.randn(n + 1, cfg.feature_width, generator=gen)
    actions = torch.rand(n, cfg.action_dim, generator=gen) * 2 - 1
    buf.add_episode(feats, actions.numpy(), actions.numpy(),
                    torch.rand(n, generator=gen).numpy())
    return buf


def test_one_update_moves_the_targets_by_tau_and_the_temperature():
    cfg = SAC_TINY
    torch.manual_seed(0)
    actor, critic = make_actor(cfg), make_critic(cfg, cfg.action_dim)
    assert isinstance(actor, GaussianActor)
    targets, temp = Targets(critic, actor, RECIPES["sac"].tau), Temperature(1.0)
    old_target = copy.deepcopy(targets.critic.state_dict())
    opts = tuple(torch.optim.Adam(m.parameters(), lr=3e-4) for m in (critic, actor, temp))
    out = update_sac(cfg, actor, critic, temp, _filled_buffer(cfg), opts,
                     torch.Generator().manual_seed(0), 1, targets)
    assert set(out) == {"critic_loss", "actor_q", "entropy", "sac_alpha"}
    assert out["sac_alpha"] != 1.0
    new = critic.state_dict()
    for k, v in targets.critic.state_dict().items():
        assert torch.allclose(v, 0.995 * old_target[k] + 0.005 * new[k], atol=1e-7), k


@pytest.mark.slow
def test_a_sac_run_learns_from_scratch_and_samples_while_collecting(tmp_path):
    from regq_agent.racing.greedy import train

    out = tmp_path / "run"
    summary = train(SAC_TINY.replace(eval_episodes=1), out)
    assert summary["epochs_tested"] == 2
    ck = load_checkpoint(out / "checkpoint.pt")
    assert ck["state"]["stage_info"]["pretrain"] == {
        "skipped": "method sac learns from scratch, on reward alone"}
    assert is_gaussian_state(ck["actor"]) and ck["sac"]["temperature"]["log_alpha"] != 0
    log = ck["state"]["log"][0]  # round 0's updates ran inside it, one per sample once the
    # buffer held a batch (8): every chunk of 10 steps x 2 episodes but none in the last round
    assert log["online_critic_steps"] == SAC_TINY.n_testing_episodes * SAC_TINY.l_testing_episodes
    assert log["critic_s"] > 0 and "actor_s" not in log and 0 < log["sac_alpha"] < 1
    assert "online_critic_steps" not in ck["state"]["log"][1]
    # the stored actions of round 0 are draws, not the deterministic actor's actions
    buf = ck["buffer"]
    actor = load_actor(out / "pretrained.pt").actor
    assert isinstance(actor, GaussianActor)
    feat = buf["feat"][:5]
    assert not torch.allclose(actor(feat, feat), buf["action"][:5])
    assert (out / "evaluation.json").is_file() and (out / "report.html").is_file()


@pytest.mark.slow
def test_a_killed_sac_run_resumes_to_the_same_weights(tmp_path, monkeypatch):
    from regq_agent.racing import epoch, greedy

    cfg = SAC_TINY.replace(epochs=2, eval_episodes=0)
    whole, broken = tmp_path / "whole", tmp_path / "broken"
    greedy.train(cfg, whole)
    # two update calls a round (chunks of 10 and 5 steps): die in epoch 1's first, after
    # epoch 0 was checkpointed
    killed_and_resumed(monkeypatch, epoch, "update_sac", cfg, broken, call=3)
    a, b = load_checkpoint(whole / "checkpoint.pt"), load_checkpoint(broken / "checkpoint.pt")
    for part in ("actor", "critic"):
        assert all(torch.equal(a[part][k], b[part][k]) for k in a[part]), part
    assert torch.equal(a["sac"]["temperature"]["log_alpha"], b["sac"]["temperature"]["log_alpha"])


def test_sac_on_pixels_is_one_line_and_exit_2(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["racing", "--preset", "smoke", "--method", "sac", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "method sac runs on obs 'state'" in err
    assert not out.exists()


def test_online_collection_stores_each_transition_once_and_calls_after_each_chunk():
    from regq_agent.racing.data import ONLINE_CHUNK_STEPS, make_env, run_test_episodes
    from regq_agent.racing.encoders import make_encoder

    cfg = SAC_TINY.replace(method="regq", l_testing_episodes=25)  # a deterministic actor
    torch.manual_seed(0)
    net, actor = make_encoder(cfg), make_actor(cfg)

    def transitions(online):
        buf = FeatureReplayBuffer(200, cfg.feature_width, cfg.action_dim, torch.float32)
        envs = [make_env(cfg) for _ in range(cfg.n_testing_episodes)]
        run_test_episodes(cfg, envs, net, actor, buf, 0, online=online)
        b = buf.batch(buf.valid_slots())
        rows = torch.cat([b.feat, b.action, b.reward[:, None], b.next_feat], 1)
        return sorted(map(tuple, rows.tolist()))

    calls: list[int] = []
    whole, chunked = transitions(None), transitions(calls.append)
    n = cfg.n_testing_episodes
    assert calls == [ONLINE_CHUNK_STEPS * n, ONLINE_CHUNK_STEPS * n, 5 * n]  # 10 + 10 + 5 steps
    assert len(whole) == 25 * n and whole == chunked


@pytest.mark.slow
@pytest.mark.parametrize("method", ["residual", "regq"])
def test_the_online_schedule_takes_a_rounds_steps_inside_it(tmp_path, method):
    from regq_agent.racing.greedy import train

    cfg = SAC_TINY.replace(method=method, schedule="online", n_gd_update_critic=7,
                           n_gd_update_actor=6, eval_episodes=0)
    train(cfg, tmp_path / "run")
    ck = load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    first, last = ck["state"]["log"]
    every = RECIPES["residual"].actor_every if method == "residual" else 1
    assert (first["online_critic_steps"], first["online_actor_steps"]) == (7, 6 // every)
    assert "actor_s" not in first and "online_critic_steps" not in last
    assert ("residual_abs" in first) == (method == "residual")


def test_the_online_schedule_refuses_what_needs_a_round_boundary():
    with pytest.raises(ValueError, match="schedule 'online' has no round boundary"):
        SAC_TINY.replace(method="regq", schedule="online", rl_keep_best=True)
    with pytest.raises(ValueError, match="schedule must be one of rounds, online"):
        SAC_TINY.replace(schedule="later")
