"""The peer methods' learning rules against hand-computed values."""

from dataclasses import replace

import pytest
import torch

from regq_agent.peers import (
    RECIPES,
    Recipe,
    dagger_actor_loss,
    ibrl_select,
    pair_min,
    qfilter_actor_loss,
    recipe,
    smoothed_action,
    td3bc_actor_loss,
)


def test_dagger_is_the_mean_squared_distance():
    pi, ref = torch.tensor([[0.5], [-0.2]]), torch.tensor([[0.0], [0.2]])
    assert dagger_actor_loss(pi, ref).item() == pytest.approx((0.25 + 0.16) / 2)
    assert dagger_actor_loss(pi, ref, torch.tensor([1.0, 3.0])).item() == pytest.approx(2.0)


def test_td3bc_normalises_q_by_its_detached_mean_magnitude():
    q = torch.tensor([2.0, -4.0], requires_grad=True)
    pi, ref = torch.tensor([[0.5], [0.0]]), torch.tensor([[0.0], [0.5]])
    loss = td3bc_actor_loss(q, pi, ref, lam=2.5)
    # -(2.5 / 3) * mean(q) + mse = -(2.5 / 3) * (-1) + (0.25 + 0.25) / 2
    assert loss.item() == pytest.approx(2.5 / 3 + 0.25)
    loss.backward()
    assert q.grad.tolist() == pytest.approx([-(2.5 / 3) / 2] * 2)  # the normaliser is constant


def test_qfilter_clones_only_where_the_reference_rates_higher():
    q_pi = torch.tensor([1.0, 3.0])
    q_ref = torch.tensor([2.0, 2.0])
    pi = torch.tensor([[0.5], [0.5]], requires_grad=True)
    ref = torch.zeros(2, 1)
    loss = qfilter_actor_loss(q_pi, q_ref, pi, ref, bc_weight=10.0)
    assert loss.item() == pytest.approx(-2.0 + 10.0 * (0.25 + 0.0) / 2)
    loss.backward()
    # d/dpi of 10 * mean(mask * (pi - ref)^2): 10 * 2 * 0.5 / 2 for the filtered-in sample only
    assert pi.grad.flatten().tolist() == pytest.approx([5.0, 0.0])


def test_ibrl_picks_the_proposal_with_the_larger_q_rl_on_ties():
    q_rl, q_il = torch.tensor([1.0, 3.0, 2.0]), torch.tensor([2.0, 2.0, 2.0])
    a_rl, a_il = torch.tensor([[0.1], [0.2], [0.3]]), torch.tensor([[-0.1], [-0.2], [-0.3]])
    chosen, il = ibrl_select(q_rl, q_il, a_rl, a_il)
    assert chosen.flatten().tolist() == pytest.approx([-0.1, 0.2, 0.3])
    assert il.tolist() == [True, False, False]


def test_shapes_and_weights_are_checked():
    with pytest.raises(ValueError, match="must match"):
        dagger_actor_loss(torch.zeros(2, 1), torch.zeros(3, 1))
    with pytest.raises(ValueError, match="Q values"):
        td3bc_actor_loss(torch.zeros(3), torch.zeros(2, 1), torch.zeros(2, 1))
    with pytest.raises(ValueError, match="bc_weight"):
        qfilter_actor_loss(torch.zeros(2), torch.zeros(2), torch.zeros(2, 1), torch.zeros(2, 1),
                           -1.0)


# ---------------------------------------------------------------- the published recipes
def test_each_published_recipe_holds_its_papers_settings():
    td3 = recipe("td3bc", "published")
    assert (td3.ensemble, td3.target, td3.tau, td3.policy_noise, td3.noise_clip,
            td3.actor_every, td3.actor_q) == (2, "min_pair", 0.005, 0.2, 0.5, 2, "first")
    ibrl = recipe("ibrl", "published")
    assert (ibrl.ensemble, ibrl.target, ibrl.tau, ibrl.explore_std, ibrl.policy_noise,
            ibrl.noise_clip, ibrl.actor_q) == (2, "min_pair", 0.01, 0.1, 0.1, 0.3, "min")
    # the state-observation ensemble is one option away, its other settings the same
    assert recipe("ibrl", "published", ibrl_critics=10) == replace(ibrl, ensemble=10)
    assert recipe("ibrl", "shared", ibrl_critics=10) == Recipe()
    with pytest.raises(ValueError, match="ibrl_critics"):
        recipe("ibrl", "published", ibrl_critics=1)
    qf = recipe("qfilter", "published")
    assert (qf.rl_weight, qf.bc_weight, qf.tau) == (1e-3, 1.0, 0.05)
    assert not any(r.boundary for r in RECIPES.values())  # regq's boundary samples are its own
    # regq and dagger have no other recipe; "shared" gives every method the paper's critic
    for method in ("regq", "dagger"):
        assert recipe(method, "published") == Recipe()
    for method in set(RECIPES) - {"sac"}:  # sac has no shared-critic form
        assert recipe(method, "shared") == Recipe()
    assert recipe("regq", "published", 3, "min_pair") == Recipe(ensemble=3, target="min_pair",
                                                               actor_q="mean")
    with pytest.raises(ValueError, match="peer_recipe"):
        recipe("td3bc", "mine")


def test_qfilter_published_weights_scale_the_rl_term_by_lambda1():
    q_pi, q_ref = torch.tensor([1.0, 3.0]), torch.tensor([2.0, 2.0])
    pi = torch.tensor([[0.5], [0.5]], requires_grad=True)
    loss = qfilter_actor_loss(q_pi, q_ref, pi, torch.zeros(2, 1), bc_weight=1.0, rl_weight=1e-3)
    assert loss.item() == pytest.approx(-1e-3 * 2.0 + (0.25 + 0.0) / 2)


def test_the_min_over_a_random_pair_is_one_pair_per_batch():
    q = torch.tensor([[1.0, 5.0], [2.0, 0.0], [3.0, 4.0]])  # (E=3, B=2)
    gen = torch.Generator().manual_seed(0)
    pair = torch.randperm(3, generator=torch.Generator().manual_seed(0))[:2]
    assert pair_min(q, gen).tolist() == q[pair].amin(0).tolist()
    assert pair_min(q[:2]).tolist() == [1.0, 0.0]  # E = 2: TD3's min of the twins
    with pytest.raises(ValueError, match="E >= 2"):
        pair_min(q[:1])


def test_target_policy_smoothing_clips_the_noise_then_the_action():
    a = torch.tensor([[0.0], [0.9], [-1.0]]).expand(3, 4000)
    out = smoothed_action(a.reshape(-1, 1), 0.2, 0.5, torch.Generator().manual_seed(0))
    out = out.reshape(3, 4000)
    assert (out[0] - 0.0).abs().max().item() <= 0.5 + 1e-6  # noise clipped at 0.5
    assert out.max().item() <= 1.0 and out.min().item() >= -1.0  # then the action range
    assert out[0].std().item() == pytest.approx(0.2 * 0.987, rel=0.05)  # clipped N(0, 0.2^2)
    assert torch.equal(smoothed_action(a, 0.0, 0.5), a)


def test_td3bc_published_takes_one_actor_step_per_two_critic_steps_and_moves_its_target():
    from regq_agent.networks import Actor
    from regq_agent.racing.replay import FeatureReplayBuffer
    from regq_agent.racing.updates import Targets, make_critic, update_actor
    from tests.conftest import TINY

    torch.manual_seed(0)
    cfg = TINY.replace(method="td3bc", n_gd_update_actor=6)
    f = cfg.feature_dim
    buf = FeatureReplayBuffer(100, f, 1)
    buf.add_episode(torch.rand(21, f).numpy(), torch.rand(20, 1).numpy() * 2 - 1,
                    torch.zeros(20, 1).numpy(), torch.ones(20).numpy())
    critic, actor = make_critic(cfg, 1), Actor(f, 1, (16,))
    targets = Targets(critic, actor, 0.005)
    opt = torch.optim.Adam(actor.parameters(), lr=1e-3)
    before = [p.clone() for p in targets.actor.parameters()]
    update_actor(cfg, actor, critic, buf, opt, torch.Generator().manual_seed(0),
                 targets=targets)
    assert opt.state[next(iter(actor.parameters()))]["step"].item() == 3  # 6 // 2
    # after each step: target <- target + 0.005 (actor - target); the actor moved every step
    assert not all(torch.equal(a, b) for a, b in zip(before, targets.actor.parameters(),
                                                     strict=True))


# ---------------------------------------------------------------- the methods in the trainer
@pytest.mark.parametrize("method", [
    pytest.param("dagger", marks=pytest.mark.slow), pytest.param("td3bc", marks=pytest.mark.slow),
    pytest.param("qfilter", marks=pytest.mark.slow), pytest.param("ibrl", marks=pytest.mark.slow)])
def test_each_method_trains_a_tiny_run(tmp_path, method):
    from regq_agent.racing.greedy import train
    from tests.conftest import TINY

    summary = train(TINY.replace(method=method), tmp_path / "run")
    assert summary["epochs_tested"] == TINY.epochs + 1
    log = summary["stages"]["epoch_log"]
    if method == "dagger":  # no critic
        assert all(e["critic_loss"] != e["critic_loss"] for e in log if "critic_loss" in e)
    ck = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)
    assert (ck["targets"] is not None) == (method != "dagger")  # published: target networks
    if method == "ibrl":
        assert all(0.0 <= e["ibrl_il_share"] <= 1.0 for e in log)
        assert len([k for k in ck["critic"] if k.endswith("net.0.weight")]) == 2  # twin critics
        pre = torch.load(tmp_path / "run" / "pretrained.pt", weights_only=False)
        for k, v in ck["proposer"].items():  # the proposer stays the pretrained actor
            assert torch.equal(v, pre["actor"][k])


def test_dagger_and_ibrl_change_what_they_claim():
    """dagger takes no critic step; ibrl's TD target uses the better of the two proposals."""
    from regq_agent.networks import Actor, Critic
    from regq_agent.racing.replay import FeatureReplayBuffer
    from regq_agent.racing.updates import update_critic
    from tests.conftest import TINY

    torch.manual_seed(0)
    f = TINY.feature_dim
    buf = FeatureReplayBuffer(100, f, 1)
    buf.add_episode(torch.rand(21, f).numpy(), torch.rand(20, 1).numpy() * 2 - 1,
                    torch.zeros(20, 1).numpy(), torch.ones(20).numpy())
    critic, actor = Critic(f, 1, (16,)), Actor(f, 1, (16,))
    before = [p.clone() for p in critic.parameters()]
    opt = torch.optim.Adam(critic.parameters(), lr=1e-3)
    loss = update_critic(TINY.replace(method="dagger"), critic, actor, buf, opt,
                         torch.Generator().manual_seed(0), 5)
    assert loss != loss and all(torch.equal(a, b) for a, b in zip(before, critic.parameters(),
                                                                      strict=True))

    # a proposer the critic rates far higher raises every TD target, so the loss differs
    class Better(torch.nn.Module):
        def forward(self, feat, prev):
            return torch.ones(feat.shape[0], 1)

    cfg = TINY.replace(method="ibrl", boundary_weight=0.0, n_gd_update_critic=1)
    losses = []
    for proposer in (None, Better()):
        c = Critic(f, 1, (16,))
        c.load_state_dict(critic.state_dict())
        with torch.no_grad():  # make Q grow with the action
            c.net[0].weight[:, 2 * f] = 5.0
            c.net[2].weight.abs_()
        losses.append(update_critic(cfg, c, actor, buf, torch.optim.SGD(c.parameters(), lr=0.0),
                                    torch.Generator().manual_seed(1), 1, proposer))
    assert losses[0] != losses[1]


def _peers_table(tmp_path, methods, tracks):
    import csv

    from regq_agent.experiments.compare import COLUMNS, peers
    from tests.conftest import TINY

    out = tmp_path / "peers"
    rows = peers(TINY, methods, [0], out, workers=1, tracks=tracks)
    with (out / "racing_peers.csv").open() as f:
        table = list(csv.DictReader(f))
    assert tuple(table[0]) == COLUMNS and len(table) == len(rows)
    assert (out / "racing_peers.png").exists()
    return out, table


@pytest.mark.slow
def test_peers_runner_writes_one_row_per_method_seed_epoch_and_track(tmp_path):
    import json

    from tests.conftest import TINY

    out, table = _peers_table(tmp_path, ["dagger"], ["technical"])
    # the seed's pretrained actor: epoch 0's row, and the held-out track on the same episodes
    # as the final actor's (so the bot's returns there are the same)
    pre = [r for r in table if r["method"] == "pretrained"]
    assert [(r["track"], int(r["epoch"])) for r in pre] == [(TINY.track, 0), ("technical", 0)]
    done = {m: json.loads((out / "seed0" / m / "tracks.json").read_text())["technical"]
            for m in ("pretrained", "peer_dagger")}
    assert done["pretrained"]["episode_epoch"] == done["peer_dagger"]["episode_epoch"] == 2
    assert ([b["total_reward"] for b in done["pretrained"]["bot"]]
            == [b["total_reward"] for b in done["peer_dagger"]["bot"]])
    table = [r for r in table if r["method"] == "dagger"]
    default = [r for r in table if r["track"] == TINY.track]
    assert [int(r["epoch"]) for r in default] == list(range(TINY.epochs + 1))
    per_round = TINY.n_testing_episodes * TINY.l_testing_episodes
    assert [int(r["samples"]) for r in default] == [e * per_round for e in range(3)]
    held = [r for r in table if r["track"] == "technical"]
    assert len(held) == 1 and int(held[0]["epoch"]) == TINY.epochs
    assert all(float(r["pct_bot_mean"]) == float(r["pct_bot_mean"]) for r in table)  # finite
    ck = out / "seed0" / "peer_dagger" / "checkpoint.pt"
    stamp = ck.stat().st_mtime_ns
    _peers_table(tmp_path, ["dagger"], ["technical"])  # finished: nothing reruns
    assert ck.stat().st_mtime_ns == stamp


@pytest.mark.slow
def test_peers_runner_with_regq_and_ibrl_on_both_held_out_tracks(tmp_path):
    _, table = _peers_table(tmp_path, ["regq", "ibrl"], ["technical", "flowing"])
    assert {(r["method"], r["track"]) for r in table} >= {
        ("regq", "technical"), ("regq", "flowing"), ("ibrl", "technical"), ("ibrl", "flowing")}


def test_peers_cli_refuses_an_unknown_method(capsys):
    from regq_agent.run import main

    with pytest.raises(SystemExit) as exc:
        main(["peers", "--methods", "sarsa"])
    assert exc.value.code == 2
    assert "invalid choice: 'sarsa'" in capsys.readouterr().err
