"""Actor/critic shapes, Table I defaults, DDPG MLPs, soft update."""

import pytest
import torch

from regq_agent.networks import (
    PAPER_ACTOR_HIDDEN,
    PAPER_CRITIC_HIDDEN,
    Actor,
    Critic,
    MLPActor,
    MLPCritic,
    hard_update,
    soft_update,
)

torch.set_num_threads(1)


def test_table_one_defaults():
    assert PAPER_ACTOR_HIDDEN == (2002, 2002)
    assert PAPER_CRITIC_HIDDEN == (2005, 2005)
    actor = Actor()
    linears = [m for m in actor.net if isinstance(m, torch.nn.Linear)]
    # FC1: 2*1001 -> 2002, FC2: 2002 -> 2002, FC3: 2002 -> 1
    assert [(m.in_features, m.out_features) for m in linears] == [
        (2002, 2002),
        (2002, 2002),
        (2002, 1),
    ]
    critic = Critic()
    linears = [m for m in critic.net if isinstance(m, torch.nn.Linear)]
    # FC1 input: 2*1001 features + action (1) + previous action (1) = 2004
    assert [(m.in_features, m.out_features) for m in linears] == [
        (2004, 2005),
        (2005, 2005),
        (2005, 1),
    ]


def test_actor_shapes_and_range():
    actor = Actor(feature_dim=5, action_dim=2, hidden=(7, 3))
    feat, prev = torch.randn(4, 5) * 100, torch.randn(4, 5) * 100
    out = actor(feat, prev)
    assert out.shape == (4, 2)
    assert (out.abs() <= 1).all()


def test_actor_uses_both_frames():
    torch.manual_seed(0)
    actor = Actor(feature_dim=3, action_dim=1, hidden=(8,))
    feat = torch.randn(2, 3)
    assert not torch.allclose(actor(feat, feat), actor(feat, torch.zeros(2, 3)))


def test_critic_shapes_and_gradients():
    critic = Critic(feature_dim=5, action_dim=2, hidden=(6, 6))
    feat, prev = torch.randn(4, 5), torch.randn(4, 5)
    action = torch.zeros(4, 2, requires_grad=True)
    q = critic(feat, prev, action, torch.zeros(4, 2))
    assert q.shape == (4,)
    q.sum().backward()
    assert action.grad is not None and action.grad.shape == (4, 2)


@pytest.mark.parametrize("layer_norm", [False, True])
def test_critic_shared_state_term_equals_forward(layer_norm):
    # encode_state + q_from_state: the same Q and the same gradients as forward on each action
    torch.manual_seed(0)
    critic = Critic(feature_dim=7, action_dim=2, hidden=(9, 5), layer_norm=layer_norm)
    feat, prev, prev_a = torch.randn(4, 7), torch.randn(4, 7), torch.rand(4, 2) * 2 - 1
    actions = (torch.rand(3, 4, 2) * 2 - 1).requires_grad_(True)
    direct = torch.stack([critic(feat, prev, a, prev_a) for a in actions])
    grads = torch.autograd.grad(direct.square().sum(), [actions, *critic.parameters()])
    state = critic.encode_state(feat, prev, prev_a)
    shared = critic.q_from_state(state, actions)
    assert shared.shape == (3, 4)
    torch.testing.assert_close(shared, direct, rtol=1e-5, atol=1e-6)
    shared_grads = torch.autograd.grad(shared.square().sum(), [actions, *critic.parameters()])
    for g, h in zip(grads, shared_grads, strict=True):
        torch.testing.assert_close(h, g, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(critic.q_from_state(state, actions[1]), direct[1])
    with pytest.raises(ValueError, match=r"action must have shape"):
        critic.q_from_state(state, torch.zeros(3, 2))


def test_critic_has_no_output_nonlinearity():
    critic = Critic(feature_dim=2, action_dim=1, hidden=(4,))
    with torch.no_grad():
        critic.net[-1].bias.fill_(-50.0)
    q = critic(torch.zeros(1, 2), torch.zeros(1, 2), torch.zeros(1, 1), torch.zeros(1, 1))
    assert q.item() < -10


@pytest.mark.parametrize(
    "call",
    [
        lambda a, c: a(torch.zeros(2, 4), torch.zeros(2, 5)),
        lambda a, c: a(torch.zeros(2, 5), torch.zeros(3, 5)),
        lambda a, c: c(torch.zeros(2, 5), torch.zeros(2, 5), torch.zeros(2), torch.zeros(2, 1)),
        lambda a, c: c(torch.zeros(2, 5), torch.zeros(2, 5), torch.zeros(2, 1), torch.zeros(3, 1)),
    ],
)
def test_bad_shapes_raise(call):
    actor = Actor(feature_dim=5, action_dim=1, hidden=(4,))
    critic = Critic(feature_dim=5, action_dim=1, hidden=(4,))
    with pytest.raises(ValueError, match=r"shape|batch size"):
        call(actor, critic)


def test_bad_constructor_args():
    with pytest.raises(ValueError, match="hidden"):
        Actor(hidden=())
    with pytest.raises(ValueError, match="hidden"):
        Critic(hidden=(0, 5))
    with pytest.raises(ValueError, match="action_layer"):
        MLPCritic(3, 1, hidden=(4, 4), action_layer=2)


@pytest.mark.parametrize("layer_norm", [True, False])
def test_mlp_actor_critic(layer_norm):
    actor = MLPActor(obs_dim=6, act_dim=3, layer_norm=layer_norm)
    critic = MLPCritic(obs_dim=6, act_dim=3, layer_norm=layer_norm)
    obs = torch.randn(8, 6)
    a = actor(obs)
    assert a.shape == (8, 3) and (a.abs() <= 1).all()
    # Baselines' small output init: actions and Q start near 0
    assert a.abs().max() < 0.1
    q = critic(obs, a)
    assert q.shape == (8,)
    has_ln = any(isinstance(m, torch.nn.LayerNorm) for m in actor.modules())
    assert has_ln == layer_norm


def test_mlp_critic_action_at_input():
    critic = MLPCritic(obs_dim=4, act_dim=2, hidden=(5, 5), action_layer=0)
    assert critic.layers[0].in_features == 6 and critic.layers[1].in_features == 5
    critic = MLPCritic(obs_dim=4, act_dim=2, hidden=(5, 5))
    assert critic.layers[0].in_features == 4 and critic.layers[1].in_features == 7


def test_soft_update_by_hand():
    target = torch.nn.Linear(1, 1)
    source = torch.nn.Linear(1, 1)
    with torch.no_grad():
        target.weight.fill_(1.0)
        target.bias.fill_(0.0)
        source.weight.fill_(3.0)
        source.bias.fill_(10.0)
    soft_update(target, source, tau=0.1)
    # 0.9*1 + 0.1*3 = 1.2 ; 0.9*0 + 0.1*10 = 1.0
    assert target.weight.item() == pytest.approx(1.2)
    assert target.bias.item() == pytest.approx(1.0)
    hard_update(target, source)
    assert target.weight.item() == 3.0
    with pytest.raises(ValueError, match="tau"):
        soft_update(target, source, tau=1.5)
    with pytest.raises(ValueError, match=r"architecture|shape"):
        soft_update(torch.nn.Linear(2, 1), torch.nn.Linear(1, 1), tau=0.5)


def test_soft_update_buffers():
    target, source = torch.nn.BatchNorm1d(2), torch.nn.BatchNorm1d(2)
    source.running_mean.fill_(2.0)
    source.num_batches_tracked.fill_(5)
    soft_update(target, source, tau=0.5)
    # 0.5*0 + 0.5*2 = 1 ; integer counter copied
    assert target.running_mean.tolist() == [1.0, 1.0]
    assert target.num_batches_tracked.item() == 5
