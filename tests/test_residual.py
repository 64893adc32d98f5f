"""The residual peer (``--method residual``): a frozen pretrained actor plus a bounded residual
whose last layer starts at zero, learned with TD3's rules; and learning-curve points.

The residual at its start reproduces the base actor's actions exactly, stays within its bound,
trains only the residual, keeps the base frozen through a run (its weights equal
``pretrained.pt``'s), resumes, and is refused at parse time with a bad bound; a run with
``curve_samples`` writes one evaluation per point at the samples it names.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch

from regq_agent.checkpoint import load_checkpoint
from regq_agent.networks import Actor
from regq_agent.peers import RECIPES
from regq_agent.racing.actors import load_actor
from regq_agent.racing.config import RacingConfig
from regq_agent.racing.curve import due_points, samples_learned
from regq_agent.residual import ResidualActor, is_residual_state
from regq_agent.run import main
from tests.conftest import TINY, killed_and_resumed

STATE_TINY = TINY.replace(obs="state", epochs=1)


@pytest.mark.parametrize("siamese", [True, False])
def test_the_residual_starts_exactly_at_the_base_actors_actions(siamese):
    torch.manual_seed(0)
    base = Actor(6, 2, (16, 16), siamese=siamese)
    res = ResidualActor(base, Actor(6, 2, (16, 16), siamese=siamese), bound=0.3)
    feat, prev = torch.randn(50, 6) * 3, torch.randn(50, 6)
    assert torch.equal(res(feat, prev), base(feat, prev))
    assert res.mean_abs_residual(feat, prev) == 0.0


def test_the_residual_stays_within_its_bound_and_only_it_trains():
    torch.manual_seed(1)
    base = Actor(4, 2, (8,), siamese=False)
    res = ResidualActor(base, Actor(4, 2, (8,), siamese=False), bound=0.25)
    with torch.no_grad():
        for p in res.delta.parameters():
            p.normal_(0, 10.0)  # a saturated residual
    x = torch.randn(200, 4)
    a, a0 = res(x, x), base(x, x)
    assert (a - a0).abs().max() <= 0.25 + 1e-6
    assert (a - a0).abs().max() > 0.2  # it reaches its bound
    assert a.abs().max() <= 1.0
    trainable = {id(p) for p in res.trainable()}
    assert trainable == {id(p) for p in res.delta.parameters()}
    assert not any(p.requires_grad for p in res.base.parameters())
    res(x, x).sum().backward()
    assert all(p.grad is None for p in res.base.parameters())
    assert is_residual_state(res.state_dict()) and not is_residual_state(base.state_dict())


def test_a_residual_must_match_its_base_and_have_a_bound_in_range():
    base = Actor(4, 1, (8,), siamese=False)
    with pytest.raises(ValueError, match="bound"):
        ResidualActor(base, Actor(4, 1, (8,), siamese=False), bound=0.0)
    with pytest.raises(ValueError, match="read and write"):
        ResidualActor(base, Actor(4, 2, (8,), siamese=False), bound=0.3)
    for bad in (0.0, 2.5, True, float("nan")):
        with pytest.raises(ValueError, match="residual_bound"):
            RacingConfig(residual_bound=bad)


def test_the_residual_recipe_is_td3s():
    rec = RECIPES["residual"]
    assert (rec.ensemble, rec.target, rec.tau, rec.policy_noise, rec.noise_clip,
            rec.actor_every, rec.explore_std, rec.boundary) == (
        2, "min_pair", 0.005, 0.2, 0.5, 2, 0.1, False)
    assert RacingConfig(method="residual").recipe() == rec


@pytest.mark.slow
def test_a_residual_run_keeps_its_base_frozen_and_deploys_alone(tmp_path):
    from regq_agent.racing.greedy import train

    out = tmp_path / "run"
    cfg = STATE_TINY.replace(method="residual", control="steer_pedals", reference="novice")
    summary = train(cfg, out)
    assert summary["epochs_tested"] == 2
    ck = load_checkpoint(out / "checkpoint.pt")
    pre = load_checkpoint(out / "pretrained.pt")
    assert is_residual_state(ck["actor"])
    for k, v in pre["actor"].items():  # the base is the pretrained actor, untouched
        assert torch.equal(ck["actor"][f"base.{k}"], v), k
    assert any(ck["actor"][k].abs().sum() > 0 for k in ck["actor"] if k.startswith("delta."))
    assert summary["stages"]["epoch_log"][0]["residual_abs"] > 0
    actor = load_actor(out / "checkpoint.pt")  # the final actor alone: no reference needed
    assert isinstance(actor.actor, ResidualActor)
    pretrained = load_actor(out / "pretrained.pt")
    with torch.no_grad():
        last = [m for m in actor.actor.delta.net.modules() if isinstance(m, torch.nn.Linear)]
        last[-1].weight.zero_()
        last[-1].bias.zero_()
    x = torch.randn(32, cfg.feature_width)
    assert torch.equal(actor.actor(x, x), pretrained.actor(x, x))


@pytest.mark.slow
def test_a_killed_residual_run_resumes_to_the_same_weights(tmp_path, monkeypatch):
    from regq_agent.racing import epoch, greedy

    cfg = STATE_TINY.replace(method="residual", epochs=2, eval_episodes=0)
    whole, broken = tmp_path / "whole", tmp_path / "broken"
    greedy.train(cfg, whole)
    # die in epoch 1's actor phase, after epoch 0 was checkpointed
    killed_and_resumed(monkeypatch, epoch, "update_actor", cfg, broken)
    a = load_checkpoint(whole / "checkpoint.pt")["actor"]
    b = load_checkpoint(broken / "checkpoint.pt")["actor"]
    assert a.keys() == b.keys() and any(k.startswith("delta.") for k in a)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_a_bad_residual_bound_is_one_line_and_exit_2(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["racing", "--preset", "state_smoke", "--method", "residual",
                 "--residual-bound", "3", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("regq: error:") and "residual_bound" in err
    assert not out.exists()


def test_curve_points_fall_due_once_their_samples_are_learned_from():
    cfg = STATE_TINY.replace(epochs=3, n_testing_episodes=2, l_testing_episodes=100,
                             curve_samples=(150, 200, 600))
    assert [samples_learned(cfg, e) for e in range(4)] == [200, 400, 600, 600]
    assert due_points(cfg, 0, []) == [150, 200]
    assert due_points(cfg, 1, [150, 200]) == []
    assert due_points(cfg, 2, [150, 200]) == [600]
    for bad in ((0,), (200, 100), (100, 100), (True,)):
        with pytest.raises(ValueError, match="curve_samples"):
            RacingConfig(curve_samples=bad)


def test_a_run_with_curve_points_evaluates_each_once_at_its_samples(tmp_path):
    from regq_agent.racing.greedy import train

    cfg = STATE_TINY.replace(epochs=2, eval_episodes=1, curve_samples=(30, 60),
                             method="residual")
    out = tmp_path / "run"
    train(cfg, out)
    rows = list(csv.DictReader((out / "curve.csv").open()))
    assert [int(r["curve_point"]) for r in rows] == [30, 60]
    assert [int(r["samples"]) for r in rows] == [30, 60]  # 2 episodes x 15 steps a round
    first = json.loads((out / "curve_30.json").read_text())
    assert first["curve_point"] == 30 and len(first["returns"]["actor"]) == 1
    assert first["returns"]["pretrained"] is not None
    final = json.loads((out / "evaluation.json").read_text())
    last = json.loads((out / "curve_60.json").read_text())
    assert last["returns"]["actor"] == final["returns"]["actor"]  # the same, final, actor
    # the pretrained actor drove once; the final evaluation read the last point's final actor
    assert any(n.startswith("pretrained: the pretrained records of") for n in last["notes"])
    assert any(n.startswith("actor: the actor records of") for n in final["notes"])
    assert final["returns"]["pretrained"] == first["returns"]["pretrained"]


def test_the_reference_in_the_state_is_the_infos_and_leaves_the_rest_alone():
    import gymnasium as gym

    from regq_agent.racing.config import STATE_DIM
    from regq_agent.racing.data import make_env

    cfg = STATE_TINY.replace(method="residual", residual_base="reference",
                             control="steer_pedals", reference="novice")
    assert cfg.state_width == STATE_DIM + 2 and cfg.feature_width == STATE_DIM + 2
    env = make_env(cfg)
    plain = gym.make("RegQRacing-v1", obs_type="state", control="steer_pedals",
                     reference="novice", steer_range=cfg.steer_range,
                     bot_steer_limit=cfg.bot_steer_limit, max_episode_steps=15)
    obs, info = env.reset(seed=3)
    obs0, info0 = plain.reset(seed=3)
    assert env.observation_space.shape == (STATE_DIM + 2,) and env.observation_space.contains(obs)
    assert np.array_equal(obs[:STATE_DIM], obs0) and np.array_equal(obs[STATE_DIM:],
                                                                     info["reference_action"])
    for _ in range(5):
        obs, r, _, _, info = env.step(np.array([0.1, 0.5], np.float32))
        obs0, r0, _, _, info0 = plain.step(np.array([0.1, 0.5], np.float32))
        assert r == r0 and np.array_equal(obs[:STATE_DIM], obs0)
        assert np.array_equal(obs[STATE_DIM:], info["reference_action"])


@pytest.mark.slow
def test_a_residual_on_the_reference_starts_at_the_references_action(tmp_path):
    from regq_agent.racing.config import STATE_DIM
    from regq_agent.racing.greedy import train

    cfg = STATE_TINY.replace(method="residual", residual_base="reference",
                             control="steer_pedals", reference="novice")
    out = tmp_path / "run"
    assert train(cfg, out)["epochs_tested"] == 2
    actor = load_actor(out / "checkpoint.pt").actor
    assert isinstance(actor, ResidualActor)
    with torch.no_grad():
        last = [m for m in actor.delta.net.modules() if isinstance(m, torch.nn.Linear)]
        last[-1].weight.zero_()
        last[-1].bias.zero_()
    x = torch.rand(16, cfg.feature_width) * 2 - 1
    assert torch.equal(actor(x, x), x[:, STATE_DIM:STATE_DIM + 2])


def test_the_reference_base_is_refused_off_the_state_residual(tmp_path):
    for bad in (dict(obs="pixels", method="residual"), dict(obs="state", method="regq")):
        with pytest.raises(ValueError, match="residual_base 'reference' needs"):
            TINY.replace(residual_base="reference", **bad)
    with pytest.raises(ValueError, match="residual_base must be"):
        TINY.replace(residual_base="bc")
