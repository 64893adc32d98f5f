"""One regularised-DDPG update with hand-written gradients: the same numbers, no autograd.

DDPG's networks here are tiny (64-64 ReLU MLPs, batch 64), so an update is dominated by fixed
per-operation costs, not arithmetic: autograd records ~100 graph nodes, and ``Optimizer.step``
spends ~100 us in Python before its one fused kernel. This module computes the same gradients
with ~40 plain tensor operations and calls the fused Adam kernel directly, about twice as fast
on a CPU. ``ddpg.py`` uses it when the networks allow (ReLU MLPs without layer norm) and keeps
the autograd version beside it as the reference; ``tests/test_fastgrad.py`` checks the two
agree to float32 rounding over many updates.

The maths, for a batch of ``B`` transitions (eq. numbers of the paper):

- TD target ``y = r + gamma (1 - done) Q'(x', pi'(x'))`` (target networks, no gradient);
- critic loss (6) ``mean_b (Q(x, c) - y)^2``: ``dL/dQ = 2 (Q - y) / B``, then the usual
  backward through the critic's layers;
- actor loss (4), MuJoCo form, ``-mean_b [Q(x, pi) - alpha w ||pi - ref||^2]`` with
  ``w = max(0, Q(x, ref))`` a constant: ``dL/dpi = -dQ/da|_{a=pi} / B + 2 alpha w (pi - ref)
  / B``; ``dQ/da`` is the critic's backward to its action input (critic weights untouched,
  the same pre-update critic as the critic loss uses); then through ``tanh`` (``1 - pi^2``)
  and the actor's layers.

A linear layer is ``(W, b)`` with ``W`` of shape ``(out, in)`` as in ``nn.Linear``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from regq_agent.networks import MLPActor, MLPCritic

__all__ = ["FastDDPGUpdate", "backward", "check_layers", "forward", "supports"]

Layer = tuple[Tensor, Tensor]


def supports(actor: nn.Module, critic: nn.Module) -> bool:
    """Whether the hand-written update applies: ``MLPActor``/``MLPCritic`` without layer norm."""
    if not (isinstance(actor, MLPActor) and isinstance(critic, MLPCritic)):
        return False
    plain = all(isinstance(m, nn.Linear | nn.ReLU) for m in actor.net)
    return plain and all(isinstance(m, nn.Identity) for m in critic.norms)


def _actor_layers(actor: MLPActor) -> list[Layer]:
    return [(m.weight, m.bias) for m in actor.net if isinstance(m, nn.Linear)]


def _critic_layers(critic: MLPCritic) -> list[Layer]:
    return [(m.weight, m.bias) for m in (*critic.layers, critic.out)]


def forward(layers: Sequence[Layer], x: Tensor, extra: Tensor | None = None,
            extra_at: int = -1) -> tuple[Tensor, list[Tensor]]:
    """ReLU MLP forward; ``extra`` is concatenated to the input of layer ``extra_at``.

    Returns:
        The last layer's output (no activation), shape ``(B, out)``, and every layer's input
        (``(B, in_i)``, kept for :func:`backward`).
    """
    inputs = []
    h = x
    last = len(layers) - 1
    for i, (w, b) in enumerate(layers):
        if i == extra_at:
            h = torch.cat([h, extra], dim=1)
        inputs.append(h)
        h = torch.addmm(b, h, w.t())
        if i < last:
            h = h.relu_()
    return h, inputs


def check_layers(layers: Sequence[Layer], extra_at: int = -1, extra_dim: int = 0) -> None:
    """Raise ``ValueError`` unless each layer's input width is the previous layer's output
    width (plus ``extra_dim`` at layer ``extra_at``): what :func:`backward` assumes."""
    for i, (w, _) in enumerate(layers):
        if i > 0 and w.shape[1] != layers[i - 1][0].shape[0] + (extra_dim if i == extra_at else 0):
            raise ValueError(f"layer {i} has {w.shape[1]} inputs; extra_at={extra_at}, "
                             f"extra_dim={extra_dim} do not describe these layers")


def backward(layers: Sequence[Layer], inputs: Sequence[Tensor], grad_out: Tensor,
             weight_grads: bool = True, extra_at: int = -1, extra_dim: int = 0,
             ) -> tuple[list[Tensor], Tensor | None]:
    """Backward of :func:`forward` from ``dL/d(output)`` (``(B, out)``).

    Args:
        weight_grads: return ``[dW_0, db_0, dW_1, db_1, ...]`` (forward order). ``False``
            returns ``[]`` and stops at the extra input: the critic inside the actor's loss.
        extra_at, extra_dim: where the extra input joined and its width (needed in both
            modes; :func:`check_layers` validates them once, not per call); with
            ``weight_grads=False`` its gradient ``(B, extra_dim)`` is returned, else ``None``.
    """
    grads: list[Tensor] = [grad_out] * (2 * len(layers))  # placeholders, all overwritten
    g = grad_out
    for i in range(len(layers) - 1, -1, -1):
        w = layers[i][0]
        if weight_grads:
            grads[2 * i] = g.t().mm(inputs[i])
            grads[2 * i + 1] = g.sum(0)
        elif i == extra_at:
            return [], g.mm(w[:, w.shape[1] - extra_dim:])
        if i == 0:
            break
        width = w.shape[1] - (extra_dim if i == extra_at else 0)  # the previous layer's part
        d_in = g.mm(w[:, :width])
        g = torch.ops.aten.threshold_backward(d_in, inputs[i][:, :width], 0.0)
    return (grads if weight_grads else []), None


@dataclass
class FastDDPGUpdate:
    """The per-update arithmetic of ``ddpg.train`` without autograd.

    Args:
        actor, critic, actor_target, critic_target: the networks (parameters updated in place).
        optimizer: the run's ``torch.optim.Adam`` (fused, param groups actor / critic hidden
            kernels with weight decay / rest of the critic); its state (moments, step counts)
            is used and kept, so checkpoints are the same as with ``optimizer.step()``.
        gamma: discount.
        tau: soft target update coefficient.
    """

    actor: MLPActor
    critic: MLPCritic
    actor_target: MLPActor
    critic_target: MLPCritic
    optimizer: torch.optim.Optimizer
    gamma: float
    tau: float

    def __post_init__(self) -> None:
        if not supports(self.actor, self.critic):
            raise ValueError("FastDDPGUpdate needs MLPActor/MLPCritic without layer norm")
        self._a = _actor_layers(self.actor)
        self._c = _critic_layers(self.critic)
        self._at = _actor_layers(self.actor_target)
        self._ct = _critic_layers(self.critic_target)
        self._act_at = self.critic.action_layer
        self._d = self.critic.act_dim
        self._online = [t for layer in (*self._a, *self._c) for t in layer]
        self._target = [t for layer in (*self._at, *self._ct) for t in layer]
        check_layers(self._c, self._act_at, self._d)
        check_layers(self._a)
        # which gradient belongs to which parameter (by identity), for the optimizer's groups
        self._index = {id(p): k for k, p in enumerate(self._online)}
        held = [id(p) for g in self.optimizer.param_groups for p in g["params"]]
        if sorted(held) != sorted(self._index):
            raise ValueError("the optimizer must hold exactly the actor's and critic's parameters")

    def _q(self, layers: Sequence[Layer], obs: Tensor, action: Tensor
           ) -> tuple[Tensor, list[Tensor]]:
        q, inputs = forward(layers, obs, action, self._act_at)
        return q.squeeze(1), inputs

    @torch.no_grad()
    def __call__(self, obs: Tensor, action: Tensor, ref_action: Tensor, reward: Tensor,
                 next_obs: Tensor, done: Tensor, alpha: float, losses: bool = True
                 ) -> dict[str, Tensor]:
        """One update from a batch (normalised observations ``(B, O)``, actions ``(B, d)`` in
        ``[-1, 1]``, rewards and done flags ``(B,)``); returns the losses (scalar tensors), or
        ``{}`` with ``losses=False``."""
        n = obs.shape[0]
        # ---- TD target from the target networks
        a_next, _ = forward(self._at, next_obs)
        q_next, _ = self._q(self._ct, next_obs, a_next.tanh_())
        y = torch.addcmul(reward, 1.0 - done, q_next, value=self.gamma)

        # ---- critic loss (6) and its gradient
        q, c_inputs = self._q(self._c, obs, action)
        err = q - y
        critic_grads, _ = backward(self._c, c_inputs, (err * (2.0 / n)).unsqueeze(1),
                                   extra_at=self._act_at, extra_dim=self._d)

        # ---- actor loss (4): Q(x, pi) and, for alpha > 0, Q(x, ref) in one critic pass
        u, a_inputs = forward(self._a, obs)
        pi = u.tanh()
        if alpha > 0:
            q_both, pi_inputs = self._q(self._c, torch.cat([obs, obs]), torch.cat([pi, ref_action]))
            q_pi, weight = q_both[:n], q_both[n:].clamp(min=0.0)
            pi_inputs = [t[:n] for t in pi_inputs]
        else:
            q_pi, pi_inputs = self._q(self._c, obs, pi)
            weight = torch.zeros_like(q_pi)
        diff = pi - ref_action
        dq = torch.full((n, 1), -1.0 / n, dtype=obs.dtype)
        _, d_pi = backward(self._c, pi_inputs, dq, weight_grads=False,
                           extra_at=self._act_at, extra_dim=self._d)
        assert d_pi is not None
        d_pi = d_pi.addcmul(diff, weight.unsqueeze(1), value=2.0 * alpha / n)
        d_u = d_pi.mul_(pi.square().neg_().add_(1.0))
        actor_grads, _ = backward(self._a, a_inputs, d_u)

        self._adam_step(actor_grads + critic_grads)
        torch._foreach_lerp_(self._target, self._online, self.tau)
        if not losses:
            return {}
        reg = alpha * (weight * diff.square().sum(1)).mean()
        return {"critic_loss": err.square().mean(), "q_pi": q_pi.mean(), "reg": reg}

    def _adam_step(self, grads: list[Tensor]) -> None:
        """``optimizer.step()`` with these gradients: the same fused kernel, called directly."""
        for group, index, params, exp_avgs, exp_avg_sqs, steps in self._adam_groups():
            torch._foreach_add_(steps, 1)
            beta1, beta2 = group["betas"]
            torch._fused_adam_(
                params, [grads[k] for k in index], exp_avgs, exp_avg_sqs, [], steps,
                amsgrad=False, lr=group["lr"], beta1=beta1, beta2=beta2,
                weight_decay=group["weight_decay"], eps=group["eps"], maximize=False,
                grad_scale=None, found_inf=None)

    def _adam_groups(self) -> list[tuple[dict, list[int], list[Tensor], list[Tensor],
                                         list[Tensor], list[Tensor]]]:
        """Per param group: the group, gradient indices, params and Adam state lists; cached,
        rebuilt when the optimizer's state tensors were replaced (``load_state_dict``)."""
        opt = self.optimizer
        cache = getattr(self, "_groups_cache", None)
        first = opt.param_groups[0]["params"][0]
        if cache is not None and opt.state.get(first, {}).get("exp_avg") is cache[0][3][0]:
            return cache
        cache = []
        for group in opt.param_groups:
            if group.get("amsgrad") or group.get("maximize") or group.get("decoupled_weight_decay"):
                raise ValueError("FastDDPGUpdate supports plain Adam only")
            params = group["params"]
            for p in params:
                st = opt.state[p]
                if not st:  # lazily, as Adam does (fused: float32 step tensors)
                    st["step"] = torch.tensor(0.0, dtype=torch.float32)
                    st["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                    st["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
            states = [opt.state[p] for p in params]
            cache.append((group, [self._index[id(p)] for p in params], params,
                          [st["exp_avg"] for st in states], [st["exp_avg_sq"] for st in states],
                          [st["step"] for st in states]))
        self._groups_cache = cache
        return cache
