"""The hand-written DDPG update equals the autograd one (same losses, parameters, Adam state)."""

from __future__ import annotations

import copy

import pytest
import torch

from regq_agent.mujoco.ddpg import AutogradDDPGUpdate
from regq_agent.mujoco.fastgrad import FastDDPGUpdate, backward, check_layers, forward, supports
from regq_agent.networks import MLPActor, MLPCritic


def _setup(action_layer: int, seed: int = 0):
    torch.manual_seed(seed)
    actor = MLPActor(7, 3, (16, 12), layer_norm=False)
    critic = MLPCritic(7, 3, (16, 12), layer_norm=False, action_layer=action_layer)
    # lift the output layers off their tiny init so every term matters
    torch.nn.init.normal_(actor.net[-1].weight, std=0.3)
    torch.nn.init.normal_(critic.out.weight, std=0.3)
    critic.out.bias.data.fill_(0.5)
    nets = [actor, critic, copy.deepcopy(actor), copy.deepcopy(critic)]
    for net in nets[2:]:
        net.requires_grad_(False)
        for p in net.parameters():
            p.data.add_(0.05 * torch.randn_like(p))
    kernels = [layer.weight for layer in critic.layers]
    rest = [p for p in critic.parameters() if all(p is not k for k in kernels)]
    opt = torch.optim.Adam([
        {"params": list(actor.parameters()), "lr": 1e-3},
        {"params": kernels, "lr": 2e-3, "weight_decay": 1e-2},
        {"params": rest, "lr": 2e-3},
    ], fused=True)
    return nets, opt


def _batches(n: int, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    for _ in range(n):
        yield (torch.randn(32, 7, generator=g), torch.rand(32, 3, generator=g) * 2 - 1,
               torch.rand(32, 3, generator=g) * 2 - 1, torch.randn(32, generator=g),
               torch.randn(32, 7, generator=g), (torch.rand(32, generator=g) < 0.1).float())


@pytest.mark.parametrize("action_layer", [0, 1])
@pytest.mark.parametrize("alpha", [0.0, 0.5])
def test_fast_update_matches_autograd(action_layer, alpha):
    nets_a, opt_a = _setup(action_layer)
    nets_f, opt_f = _setup(action_layer)
    ref = AutogradDDPGUpdate(*nets_a, opt_a, gamma=0.99, tau=0.01)
    fast = FastDDPGUpdate(*nets_f, opt_f, gamma=0.99, tau=0.01)
    for batch in _batches(25):
        la = ref(*batch, alpha=alpha)
        lf = fast(*batch, alpha=alpha)
        for key in ("critic_loss", "q_pi", "reg"):
            torch.testing.assert_close(lf[key], la[key], rtol=1e-5, atol=1e-6)
    for net_a, net_f in zip(nets_a, nets_f, strict=True):
        for (name, pa), pf in zip(net_a.named_parameters(), net_f.parameters(), strict=True):
            assert pf.shape == pa.shape
            torch.testing.assert_close(pf, pa, rtol=1e-4, atol=1e-6, msg=name)
    for pa, pf in zip(nets_a[0].parameters(), nets_f[0].parameters(), strict=True):
        torch.testing.assert_close(opt_f.state[pf]["exp_avg_sq"], opt_a.state[pa]["exp_avg_sq"])
        assert opt_f.state[pf]["step"].item() == opt_a.state[pa]["step"].item() == 25
    # the fast path's optimizer state round-trips like the autograd one's
    opt_a.load_state_dict(opt_f.state_dict())


def test_backward_matches_autograd_input_and_weight_gradients():
    torch.manual_seed(0)
    critic = MLPCritic(5, 2, (8, 6), layer_norm=False, action_layer=1)
    layers = [(m.weight, m.bias) for m in (*critic.layers, critic.out)]
    obs, act = torch.randn(4, 5), torch.randn(4, 2, requires_grad=True)
    q = critic(obs, act)
    grad_q = torch.randn(4)
    q.backward(grad_q)
    with torch.no_grad():
        out, inputs = forward(layers, obs, act.detach(), extra_at=1)
        torch.testing.assert_close(out.squeeze(1), q.detach())
        grads, _ = backward(layers, inputs, grad_q.unsqueeze(1), extra_at=1, extra_dim=2)
        _, d_act = backward(layers, inputs, grad_q.unsqueeze(1), weight_grads=False,
                            extra_at=1, extra_dim=2)
    for g, p in zip(grads, [t for layer in layers for t in layer], strict=True):
        torch.testing.assert_close(g, p.grad)
    torch.testing.assert_close(d_act, act.grad)
    check_layers(layers, extra_at=1, extra_dim=2)
    with pytest.raises(ValueError, match="extra_at"):
        check_layers(layers)  # the layers do not fit without the extra input


def test_optimizer_must_hold_exactly_the_online_parameters():
    (actor, critic, actor_t, critic_t), _ = _setup(0)
    opt = torch.optim.Adam(actor.parameters(), fused=True)  # the critic is missing
    with pytest.raises(ValueError, match="exactly"):
        FastDDPGUpdate(actor, critic, actor_t, critic_t, opt, 0.99, 0.01)


def test_layer_norm_networks_use_autograd():
    actor = MLPActor(4, 2, (8,), layer_norm=True)
    critic = MLPCritic(4, 2, (8,), layer_norm=True, action_layer=0)
    assert not supports(actor, critic)
    plain = MLPCritic(4, 2, (8,), layer_norm=False, action_layer=0)
    assert supports(MLPActor(4, 2, (8,), layer_norm=False), plain)
    opt = torch.optim.Adam([*actor.parameters(), *critic.parameters()])
    with pytest.raises(ValueError, match="layer norm"):
        FastDDPGUpdate(actor, critic, copy.deepcopy(actor), copy.deepcopy(critic), opt, 0.99, 0.01)
