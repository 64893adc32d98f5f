"""Each loss of `regq_agent.losses` against numbers computed by hand."""

import math

import pytest
import torch

from regq_agent import losses


def test_supervised_loss_by_hand():
    pred = torch.tensor([[0.5, -0.2], [0.0, 0.1]])
    target = torch.tensor([[1.0, 0.0], [-0.5, 0.1]])
    # row 0: |0.5-1|/(1+0.01) + |-0.2-0|/(0+0.01) = 0.5/1.01 + 20     = 20.4950495...
    # row 1: |0-(-0.5)|/(0.5+0.01) + |0.1-0.1|/(0.1+0.01) = 0.5/0.51 = 0.9803921...
    # mean: (20.4950495 + 0.9803922) / 2 = 10.7377208
    expected = (0.5 / 1.01 + 20.0 + 0.5 / 0.51) / 2
    assert losses.supervised_loss(pred, target).item() == pytest.approx(expected, rel=1e-6)
    assert expected == pytest.approx(10.7377208, rel=1e-6)


def test_supervised_loss_custom_eps_and_grad():
    pred = torch.tensor([[2.0]], requires_grad=True)
    target = torch.tensor([[1.0]], requires_grad=True)
    # |2-1|/(1+1) = 0.5 ; d/dpred = sign(1)/(1+1) = 0.5
    loss = losses.supervised_loss(pred, target, eps=1.0)
    assert loss.item() == pytest.approx(0.5)
    loss.backward()
    assert pred.grad.item() == pytest.approx(0.5)
    assert target.grad is None  # the label is a constant


def test_rho_by_hand():
    pi = torch.tensor([[0.3, 0.4], [0.0, 0.0]])
    ref = torch.tensor([[0.0, 0.0], [0.6, 0.8]])
    # row 0: (0.09+0.16)/(0+1e-4) = 0.25/1e-4 = 2500
    # row 1: (0.36+0.64)/(1+1e-4) = 1/1.0001 = 0.99990001
    out = losses.rho(pi, ref)
    assert out.shape == (2,)
    assert out.tolist() == pytest.approx([2500.0, 0.99990001], rel=1e-5)


def test_rho_grad_only_to_pi():
    pi = torch.tensor([[1.0]], requires_grad=True)
    ref = torch.tensor([[0.5]], requires_grad=True)
    # rho = (1-0.5)^2/(0.25+1e-4); d/dpi = 2*(0.5)/0.2501 = 3.99840064
    losses.rho(pi, ref).sum().backward()
    assert pi.grad.item() == pytest.approx(1.0 / 0.2501, rel=1e-5)
    assert ref.grad is None


def test_td_target_by_hand():
    reward = torch.tensor([1.0, 2.0, 0.5])
    q_next = torch.tensor([10.0, -4.0, 3.0], requires_grad=True)
    # 1 + 0.9*10 = 10 ; 2 + 0.9*(-4) = -1.6 ; 0.5 + 0.9*3 = 3.2
    y = losses.td_target(reward, q_next, gamma=0.9)
    assert y.tolist() == pytest.approx([10.0, -1.6, 3.2])
    assert not y.requires_grad
    # done on the middle sample: 2 + 0 = 2
    done = torch.tensor([0.0, 1.0, 0.0])
    y = losses.td_target(reward, q_next, gamma=0.9, done=done)
    assert y.tolist() == pytest.approx([10.0, 2.0, 3.2])
    # bool done works too
    y = losses.td_target(reward, q_next, gamma=0.9, done=done.bool())
    assert y.tolist() == pytest.approx([10.0, 2.0, 3.2])


def test_critic_td_loss_by_hand():
    q = torch.tensor([1.0, 2.0, 3.0], requires_grad=True)
    target = torch.tensor([0.0, 2.0, 5.0], requires_grad=True)
    # errors 1, 0, -2 -> squares 1, 0, 4 -> mean 5/3
    loss = losses.critic_td_loss(q, target)
    assert loss.item() == pytest.approx(5.0 / 3.0)
    loss.backward()
    # d/dq = 2*(q - y)/3 = [2/3, 0, -4/3]
    assert q.grad.tolist() == pytest.approx([2 / 3, 0.0, -4 / 3])
    assert target.grad is None


def test_boundary_loss_by_hand():
    q_low = torch.tensor([1.0, -1.0])
    q_high = torch.tensor([2.0, 0.0])
    # mean(1, 1) + mean(4, 0) = 1 + 2 = 3
    assert losses.boundary_loss(q_low, q_high).item() == pytest.approx(3.0)


def test_boundary_actions():
    low, high = losses.boundary_actions(torch.zeros(3, 2))
    assert low.shape == high.shape == (3, 2)
    assert (low == -1).all() and (high == 1).all()


def test_regularised_actor_loss_by_hand():
    q_pi = torch.tensor([4.0, 2.0], requires_grad=True)
    q_ref = torch.tensor([10.0, 5.0], requires_grad=True)
    rho_value = torch.tensor([0.1, 0.4], requires_grad=True)
    # f = q_pi - alpha*q_ref*rho = [4 - 0.5*10*0.1, 2 - 0.5*5*0.4] = [3.5, 1.0]
    # loss = -mean(f) = -2.25
    loss = losses.regularised_actor_loss(q_pi, q_ref, rho_value, alpha=0.5)
    assert loss.item() == pytest.approx(-2.25)
    loss.backward()
    assert q_pi.grad.tolist() == pytest.approx([-0.5, -0.5])  # -1/B
    # d/drho = alpha*q_ref/B = [0.5*10/2, 0.5*5/2] = [2.5, 1.25]
    assert rho_value.grad.tolist() == pytest.approx([2.5, 1.25])
    assert q_ref.grad is None  # w(x) = Q(x, ref(x)) is a constant weight


def test_regularised_actor_loss_alpha_zero_is_pure_rl():
    q_pi = torch.tensor([4.0, 2.0])
    # -mean(4, 2) = -3
    out = losses.regularised_actor_loss(q_pi, torch.ones(2), torch.ones(2), alpha=0.0)
    assert out.item() == pytest.approx(-3.0)


def test_regularised_actor_loss_chain_through_rho():
    # eq (5): dF/dpi = dQ/dpi - alpha * w * drho/dpi, checked on one scalar sample.
    pi = torch.tensor([[0.5]], requires_grad=True)
    ref = torch.tensor([[0.0]])
    q_pi = 3.0 * pi[:, 0]  # dQ/dpi = 3
    q_ref = torch.tensor([2.0])
    r = losses.rho(pi, ref)  # = pi^2 / 1e-4 ; drho/dpi = 2*0.5/1e-4 = 1e4
    loss = losses.regularised_actor_loss(q_pi, q_ref, r, alpha=1e-3)
    loss.backward()
    # d(loss)/dpi = -(3 - 1e-3*2*1e4) = -(3 - 20) = 17
    assert pi.grad.item() == pytest.approx(17.0, rel=1e-5)


def test_ddpg_regularised_actor_loss_by_hand():
    q_pi = torch.tensor([1.0, 3.0], requires_grad=True)
    q_ref = torch.tensor([-2.0, 4.0], requires_grad=True)
    pi = torch.tensor([[0.5, 0.0], [0.2, -0.1]], requires_grad=True)
    ref = torch.tensor([[0.0, 0.0], [0.0, 0.1]], requires_grad=True)
    # weights max(0, q_ref) = [0, 4]
    # ||pi-ref||^2 = [0.25, 0.04+0.04] = [0.25, 0.08]
    # f = [1 - 0.1*0*0.25, 3 - 0.1*4*0.08] = [1, 2.968] ; loss = -(3.968)/2 = -1.984
    loss = losses.ddpg_regularised_actor_loss(q_pi, q_ref, pi, ref, alpha=0.1)
    assert loss.item() == pytest.approx(-1.984)
    loss.backward()
    assert q_ref.grad is None and ref.grad is None
    # d/dpi row 0: weight 0 -> [0, 0]; row 1: alpha*4*2*(pi-ref)/B = 0.1*4*2*[0.2,-0.2]/2
    #   = [0.08, -0.08]
    assert pi.grad.flatten().tolist() == pytest.approx([0.0, 0.0, 0.08, -0.08])


def test_exponential_decay_by_hand():
    # 1 * 0.01 ** (10000/20000) = 0.01 ** 0.5 = 0.1
    assert losses.exponential_decay(1.0, 10000) == pytest.approx(0.1)
    assert losses.exponential_decay(1.0, 0) == 1.0
    # 2 * 0.01 ** 2 = 2e-4
    assert losses.exponential_decay(2.0, 40000) == pytest.approx(2e-4)
    # staircase: floor(30000/20000) = 1 -> 0.5 * 0.01 = 0.005
    assert losses.exponential_decay(0.5, 30000, staircase=True) == pytest.approx(0.005)
    # custom rate/period: 1 * 0.5 ** (3/2) = 0.35355339
    assert losses.exponential_decay(1.0, 3, rate=0.5, period=2) == pytest.approx(math.sqrt(0.125))


@pytest.mark.parametrize(
    "call",
    [
        lambda: losses.supervised_loss(torch.zeros(3, 2), torch.zeros(3, 1)),
        lambda: losses.supervised_loss(torch.zeros(3), torch.zeros(3)),
        lambda: losses.rho(torch.zeros(2, 2), torch.zeros(3, 2)),
        lambda: losses.td_target(torch.zeros(3), torch.zeros(3, 1), 0.9),
        lambda: losses.td_target(torch.zeros(3), torch.zeros(3), 0.9, done=torch.zeros(2)),
        lambda: losses.critic_td_loss(torch.zeros(4, 1), torch.zeros(4)),
        lambda: losses.boundary_loss(torch.zeros(4), torch.zeros(5)),
        lambda: losses.regularised_actor_loss(torch.zeros(2), torch.zeros(2), torch.zeros(3), 1.0),
        lambda: losses.ddpg_regularised_actor_loss(
            torch.zeros(2), torch.zeros(2), torch.zeros(3, 1), torch.zeros(3, 1), 1.0
        ),
    ],
)
def test_shape_mismatch_raises(call):
    with pytest.raises(ValueError, match="shape"):
        call()


@pytest.mark.parametrize(
    "call",
    [
        lambda: losses.td_target(torch.zeros(1), torch.zeros(1), gamma=1.5),
        lambda: losses.regularised_actor_loss(torch.zeros(1), torch.zeros(1), torch.zeros(1), -1),
        lambda: losses.exponential_decay(1.0, 10, period=0),
        lambda: losses.exponential_decay(1.0, -1),
        lambda: losses.supervised_loss(torch.zeros(1, 1), torch.zeros(1, 1), eps=0.0),
    ],
)
def test_bad_arguments_raise(call):
    with pytest.raises(ValueError):
        call()


def test_not_a_tensor_raises():
    with pytest.raises(TypeError, match=r"torch\.Tensor"):
        losses.rho([[0.0]], torch.zeros(1, 1))
