"""Per-epoch diagnostics of the racing agent's RL stage: why a run went up or down.

After each epoch's updates :func:`epoch_diagnostics` measures, on a fixed-size sample of the
replay buffer drawn with its own generator (so the training's random stream is untouched):

* ``td_error_rms``: root-mean-square TD error ``Q(x, c) - r - gamma Q(x', pi(x'))`` (reward
  units after ``reward_scale``);
* ``q_pi_mean`` and ``q_ref_mean``: ``Q(x, pi(x))`` and ``Q(x, ref(x))``; ``share_w_pos``: the
  share of states with ``Q(x, ref(x)) > 0`` (where eq. (4)'s weight pulls towards the bot);
* ``grad_q_norm`` and ``grad_reg_norm``: Frobenius norms of the gradients of the actor loss's
  two terms, ``-mean Q(x, pi)`` and ``alpha mean w rho``, with respect to the actor output
  ``pi`` (``(B, d)``), and ``grad_ratio = grad_reg_norm / grad_q_norm``;
* ``share_dq_towards_zero``: share of states where ``dQ/da`` at ``pi`` points towards the
  zero action (``<dQ/da, pi> < 0``): the critic pulling the steering straight;
* ``dqda_mean``, ``dqda_std``: mean and standard deviation over the sample (and the action
  dimensions) of the critic's action gradient ``dQ/da`` at the actor's action, and
  ``dqda_rel = mean |dQ/da| / mean |Q(x, pi)|`` (per unit of action, a share of Q; it
  compares critics of different horizons, whose Q scales as 1 / (1 - gamma)), from
  :func:`action_gradient`;
* ``dataset_loss7``: loss (7) of the acting actor on the whole supervised dataset (it rises when
  the RL stage forgets what pretraining taught);

and the epoch's test episodes give ``mean_abs_action`` and ``mean_abs_ref`` (mean ``|pi|`` driven
and the bot's ``|ref|`` on the same states, over every action dimension). :func:`q_curves`
evaluates ``Q(x, a)`` over ``a in [-1, 1]`` for a few fixed states (the paper's Figs. 4-5),
plotted by :func:`plot_q_curves`.

:func:`column_info` gives each column the group it belongs to (:data:`GROUPS`: critic, actor,
regulariser, data), a title in words and its unit; :func:`plot_diagnostics` draws one group's
columns against the run's epochs, the run page's diagnostics panels.

With more than one action dimension (``--control steer_pedals``: ``steer``, ``pedal``) each
dimension ``<name>`` adds columns (:func:`diagnostic_columns`): from the test episodes
``mean_abs_action_<name>``, ``mean_abs_ref_<name>`` and ``mean_abs_diff_<name>`` (mean
``|a_j|``, ``|ref_j|``, ``|a_j - ref_j|``, action units), and from the replay sample
``dq_da_<name>`` and ``abs_dq_da_<name>`` (the batch mean of ``dQ/da_j`` at ``pi`` and of its
magnitude); :func:`q_curves` then sweeps each dimension in turn, the others held at the
actor's action.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from regq_agent.losses import supervised_loss
from regq_agent.networks import Actor, Critic
from regq_agent.racing.replay import FeatureBatch

#: ``diagnostics.csv`` columns, in order; the training means are empty in the last row.
DIAGNOSTIC_COLUMNS = (
    "epoch", "critic_loss", "actor_q", "reg", "td_error_rms", "q_pi_mean", "q_ref_mean",
    "share_w_pos", "grad_q_norm", "grad_reg_norm", "grad_ratio", "share_dq_towards_zero",
    "mean_abs_action", "mean_abs_ref", "dataset_loss7", "dqda_mean", "dqda_std", "dqda_rel",
)  # fmt: skip
#: Per-dimension columns for ``d > 1``, ``{}`` standing for the dimension's name.
PER_DIMENSION_COLUMNS = ("mean_abs_action_{}", "mean_abs_ref_{}", "mean_abs_diff_{}",
                         "dq_da_{}", "abs_dq_da_{}")
#: Columns that exist only for epochs followed by updates.
TRAINING_COLUMNS = ("critic_loss", "actor_q", "reg")
#: Actions at which :func:`q_curves` evaluates the critic.
CURVE_ACTIONS = torch.linspace(-1.0, 1.0, 101)


@dataclass(frozen=True)
class ColumnInfo:
    """What a ``diagnostics.csv`` column is, for a reader: its group, title and unit."""

    group: str  #: one of :data:`GROUPS` (``"other"`` for a column this module does not know)
    title: str  #: what the column measures, in words
    unit: str  #: its unit; "Q units" are the critic's: discounted reward x ``reward_scale``


#: The diagnostics' groups, in the page's order, with what each group's columns come from.
GROUPS = {
    "critic": "the critic after the epoch's updates, on a replay sample",
    "actor": "the actor's objective and actions",
    "regulariser": "eq. (4)'s term alpha w rho, which pulls the actor towards the reference",
    "data": "the reference's actions and the supervised dataset",
}
_Q = "Q units"
_DQDA = "Q units per action unit"
_SHARE = "share of states, 0-1"
_ACTION = "action units, [-1, 1]"
_INFO = {
    "critic_loss": ColumnInfo("critic", "critic loss, mean over the epoch's updates",
                              "Q units squared"),
    "td_error_rms": ColumnInfo("critic", "RMS TD error Q(x, c) - r - gamma Q(x', pi(x'))", _Q),
    "q_pi_mean": ColumnInfo("critic", "mean Q(x, pi(x)), the actor's action", _Q),
    "q_ref_mean": ColumnInfo("critic", "mean Q(x, ref(x)), the reference's action", _Q),
    "dqda_mean": ColumnInfo("critic", "mean dQ/da at the actor's action", _DQDA),
    "dqda_std": ColumnInfo("critic", "spread (std) of dQ/da at the actor's action", _DQDA),
    "dqda_rel": ColumnInfo("critic", "mean |dQ/da| / mean |Q(x, pi)|", "per action unit"),
    "share_dq_towards_zero": ColumnInfo("critic", "states where dQ/da points to a = 0", _SHARE),
    "actor_q": ColumnInfo("actor", "Q term: mean Q(x, pi(x)) over the epoch's updates", _Q),
    "grad_q_norm": ColumnInfo("actor", "norm of the Q term's gradient in pi", _DQDA),
    "mean_abs_action": ColumnInfo("actor", "mean |pi| in the test episodes", _ACTION),
    "reg": ColumnInfo("regulariser", "mean w rho over the epoch's updates (no alpha)",
                      "distance units (rho)"),
    "grad_reg_norm": ColumnInfo("regulariser", "norm of the alpha w rho term's gradient in pi",
                                "loss units per action unit"),
    "grad_ratio": ColumnInfo("regulariser", "gradient norms: regulariser / Q term", "ratio"),
    "share_w_pos": ColumnInfo("regulariser", "states with Q(x, ref) > 0 (the weight pulls)",
                              _SHARE),
    "mean_abs_ref": ColumnInfo("data", "mean |ref| on the test episodes' states", _ACTION),
    "dataset_loss7": ColumnInfo("data", "loss (7) of the actor on the supervised dataset",
                                "relative L1 error"),
}
#: :data:`PER_DIMENSION_COLUMNS`' info, ``{}`` the dimension's name.
_PER_DIMENSION_INFO = {
    "mean_abs_action_": ColumnInfo("actor", "mean |pi_{}| in the test episodes", _ACTION),
    "mean_abs_ref_": ColumnInfo("data", "mean |ref_{}| on the test episodes' states", _ACTION),
    "mean_abs_diff_": ColumnInfo("regulariser", "mean |pi_{} - ref_{}| in the test episodes",
                                 _ACTION),
    "abs_dq_da_": ColumnInfo("critic", "mean |dQ/da_{}| at the actor's action", _DQDA),
    "dq_da_": ColumnInfo("critic", "mean dQ/da_{} at the actor's action", _DQDA),
}


def column_info(column: str) -> ColumnInfo:
    """The group, title and unit of a ``diagnostics.csv`` column; a column this module does not
    compute (a newer or hand-made file's) is in group ``"other"`` under its own name."""
    if column in _INFO:
        return _INFO[column]
    for prefix, info in _PER_DIMENSION_INFO.items():
        if column.startswith(prefix) and len(column) > len(prefix):
            name = column[len(prefix):]
            return ColumnInfo(info.group, info.title.replace("{}", name), info.unit)
    return ColumnInfo("other", column, "")


def grouped_columns(columns: Sequence[str]) -> dict[str, list[str]]:
    """``columns`` (``epoch`` left out) by :func:`column_info` group, in :data:`GROUPS`' order
    and then ``"other"``; groups without a column are left out."""
    groups: dict[str, list[str]] = {g: [] for g in (*GROUPS, "other")}
    for c in columns:
        if c != "epoch":
            groups[column_info(c).group].append(c)
    return {g: cs for g, cs in groups.items() if cs}


def plot_diagnostics(path: Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str],
                     epochs: Sequence[int], title: str = "") -> None:
    """One panel per column against the epoch, every panel over the same ``epochs``.

    Args:
        path: PNG file to write.
        rows: ``diagnostics.csv`` rows (an ``epoch`` key and numbers or strings; an empty cell,
            as the last epoch's training columns, or an epoch without a row is a gap).
        columns: the columns to draw (one :func:`grouped_columns` group), titled and labelled
            by :func:`column_info`.
        epochs: the run's epochs, the x axis of every panel (integer ticks).
        title: figure title.
    """
    from matplotlib.ticker import MaxNLocator

    from regq_agent.experiments.plots import _save, plt

    if not columns:
        raise ValueError("plot_diagnostics needs at least one column")
    xs = sorted({int(e) for e in epochs} | {int(float(r["epoch"])) for r in rows})
    by_epoch = {int(float(r["epoch"])): r for r in rows}
    n_cols = min(4, len(columns))
    n_rows = -(-len(columns) // n_cols)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(3.1 * n_cols, 2.5 * n_rows + 0.4),
                             dpi=90, squeeze=False, sharex=True)
    for ax, column in zip(axes.flat, columns, strict=False):
        ys = [_number(by_epoch.get(e, {}).get(column)) for e in xs]
        ax.plot(xs, ys, marker="o", ms=3.5, lw=1.2)  # NaN: a gap in the line
        info = column_info(column)
        ax.set_title(info.title, fontsize=8)
        ax.set_ylabel(info.unit, fontsize=7)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        if all(math.isnan(y) for y in ys):
            ax.text(0.5, 0.5, "no value yet", ha="center", va="center", fontsize=8,
                    color="0.4", transform=ax.transAxes)
    for ax in list(axes.flat)[len(columns):]:
        ax.axis("off")
    for ax in axes.flat:
        ax.set_xlim(xs[0] - 0.3, xs[-1] + 0.3)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.tick_params(labelbottom=True)
    for ax in axes[-1]:
        ax.set_xlabel("epoch (0 = pretrained actor)", fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    _save(fig, path, tight=False)


def _number(value: Any) -> float:
    """A diagnostics cell as a float; an empty or missing cell is NaN."""
    return math.nan if value is None or value == "" else float(value)


def diagnostic_columns(names: Sequence[str] = ("steer",)) -> tuple[str, ...]:
    """``diagnostics.csv``'s columns for actions whose dimensions are ``names``: the
    :data:`DIAGNOSTIC_COLUMNS`, then for ``d > 1`` the :data:`PER_DIMENSION_COLUMNS` of each
    dimension."""
    if len(names) < 2:
        return DIAGNOSTIC_COLUMNS
    return DIAGNOSTIC_COLUMNS + tuple(c.format(n) for n in names for c in PER_DIMENSION_COLUMNS)


def epoch_diagnostics(
    batch: FeatureBatch, actor: Actor, critic: Critic, *, gamma: float, reward_scale: float,
    alpha: float, weight: Callable[[Tensor], Tensor], distance: Callable[[Tensor, Tensor], Tensor],
    dataset_loss7: float, names: Sequence[str] = ("steer",),
) -> dict[str, float]:
    """The critic and actor columns of one ``diagnostics.csv`` row (see the module docstring).

    Args:
        batch: replay sample, ``B`` rows.
        actor: the acting actor (the one the test episodes drive).
        critic: the critic after the epoch's updates.
        gamma, reward_scale: the TD target's discount and reward factor.
        alpha: the regulariser weight of eq. (4).
        weight: ``Q(x, ref) (B,) -> w (B,)`` as the actor loss uses it.
        distance: ``(pi (B, d), ref (B, d)) -> rho (B,)`` as the actor loss uses it.
        dataset_loss7: loss (7) of ``actor`` on the supervised dataset (computed by the caller).
        names: the action dimensions' names; for ``d > 1`` the row adds ``dq_da_<name>`` and
            ``abs_dq_da_<name>``.
    """
    with torch.no_grad():
        q = critic(batch.feat, batch.prev_feat, batch.action, batch.prev_action)
        q_next = critic(batch.next_feat, batch.next_prev_feat,
                        actor(batch.next_feat, batch.next_prev_feat), batch.next_prev_action)
        td = q - (batch.reward * reward_scale + gamma * (1.0 - batch.terminated) * q_next)
        q_ref = critic(batch.feat, batch.prev_feat, batch.ref_action, batch.prev_action)
        pi = actor(batch.feat, batch.prev_feat)
    a = pi.clone().requires_grad_(True)
    q_pi = critic(batch.feat, batch.prev_feat, a, batch.prev_action)
    (grad_q,) = torch.autograd.grad(-q_pi.mean(), a)
    a_reg = pi.clone().requires_grad_(True)
    reg = alpha * (weight(q_ref) * distance(a_reg, batch.ref_action)).mean()
    (grad_reg,) = torch.autograd.grad(reg, a_reg) if reg.requires_grad else (
        torch.zeros_like(pi),)
    gq, gr = float(grad_q.norm()), float(grad_reg.norm())
    # dQ/da = -B * grad_q; it points towards 0 where <dQ/da, pi> < 0
    towards_zero = ((-grad_q * pi).sum(dim=1) < 0).float().mean()
    per_dim: dict[str, float] = {}
    if len(names) > 1:
        dq_da = -grad_q * grad_q.shape[0]  # (B, d): each state's dQ/da at pi
        for j, name in enumerate(names):
            per_dim[f"dq_da_{name}"] = float(dq_da[:, j].mean())
            per_dim[f"abs_dq_da_{name}"] = float(dq_da[:, j].abs().mean())
    return {
        **action_gradient(q_pi.detach(), -grad_q * grad_q.shape[0]),
        "td_error_rms": float(td.pow(2).mean().sqrt()),
        "q_pi_mean": float(q_pi.detach().mean()),
        "q_ref_mean": float(q_ref.mean()),
        "share_w_pos": float((q_ref > 0).float().mean()),
        "grad_q_norm": gq,
        "grad_reg_norm": gr,
        "grad_ratio": gr / gq if gq > 0 else math.inf,
        "share_dq_towards_zero": float(towards_zero),
        "dataset_loss7": dataset_loss7,
        **per_dim,
    }


def action_gradient(q_pi: Tensor, dqda: Tensor) -> dict[str, float]:
    """The ``dqda_*`` columns from ``Q(x, pi)`` ``(B,)`` and ``dQ/da`` at ``pi`` ``(B, d)``."""
    q_scale = float(q_pi.abs().mean())
    return {"dqda_mean": float(dqda.mean()), "dqda_std": float(dqda.std(unbiased=False)),
            "dqda_rel": float(dqda.abs().mean()) / q_scale if q_scale > 0 else math.nan}


def dataset_loss(actor: Actor, feat: Tensor, prev_feat: Tensor, labels: Tensor, eps: float,
                 chunk: int = 2048) -> float:
    """Loss (7) of ``actor`` on a whole dataset (features ``(N, F)``, labels ``(N, d)``)."""
    with torch.no_grad():
        preds = [actor(feat[i:i + chunk].float(), prev_feat[i:i + chunk].float())
                 for i in range(0, len(feat), chunk)]
    return float(supervised_loss(torch.cat(preds), labels, eps))


def pick_probe_states(batch: FeatureBatch, k: int = 4) -> dict[str, Tensor]:
    """``k`` states of a replay sample spread over the bot's steering, for :func:`q_curves`.

    The states at the 5%, 35%, 65% and 95% quantiles (for ``k = 4``) of the first reference
    action component: hard left, mild left, mild right, hard right on the racing task.
    """
    order = torch.argsort(batch.ref_action[:, 0])
    n = len(order)
    picks = order[[min(n - 1, int((0.05 + 0.9 * j / max(1, k - 1)) * n)) for j in range(k)]]
    return {"feat": batch.feat[picks].clone(), "prev_feat": batch.prev_feat[picks].clone(),
            "prev_action": batch.prev_action[picks].clone(),
            "ref_action": batch.ref_action[picks].clone()}


def q_curves(critic: Critic, actor: Actor, states: Mapping[str, Tensor]) -> list[dict[str, Any]]:
    """``Q(x, a)`` over :data:`CURVE_ACTIONS` in one action dimension, the others at the actor's.

    Returns one row per (state, action): ``state``, ``ref_action``, ``actor_action`` (the
    swept dimension's), ``action``, ``q``. With one action dimension that is the steering;
    with ``d > 1`` each dimension is swept in turn and the rows carry ``dim``, its index.
    """
    rows = []
    d = actor.action_dim
    with torch.no_grad():
        pi = actor(states["feat"], states["prev_feat"])
        m = len(CURVE_ACTIONS)
        for j in range(d):
            for s in range(len(pi)):
                actions = pi[s].repeat(m, 1)
                actions[:, j] = CURVE_ACTIONS
                q = critic(states["feat"][s].repeat(m, 1), states["prev_feat"][s].repeat(m, 1),
                           actions, states["prev_action"][s].repeat(m, 1))
                first = {"dim": j} if d > 1 else {}
                rows += [{**first, "state": s, "ref_action": float(states["ref_action"][s, j]),
                          "actor_action": float(pi[s, j]), "action": float(a), "q": float(v)}
                         for a, v in zip(CURVE_ACTIONS, q, strict=True)]
    return rows


def plot_q_curves(path: Path, rows: Sequence[Mapping[str, Any]], title: str = "",
                  names: Sequence[str] = ("steering",)) -> None:
    """Figs. 4-5 style: ``Q(x, a)`` against ``a`` per probe state, one line per epoch; with
    rows that carry ``dim`` (``d > 1``) one row of panels per swept action dimension.

    The epochs are told apart by colour (dark to light with the epoch), line style and width:
    a later epoch is drawn thinner on top of an earlier one, so a curve that another covers
    still shows as its outline. An epoch whose curves are those of an earlier epoch in every
    panel is named so in the legend (the last epoch has no updates after its test round, so
    its critic is the one before it); where that holds in some panels only, the panel says so.

    Args:
        path: PNG file to write.
        rows: :func:`q_curves` rows with an ``epoch`` key added (numbers, or the strings of
            ``critic_q.csv``).
        title: figure title.
        names: the action dimensions' names, for the x labels.
    """
    from regq_agent.experiments.plots import _save, plt

    if not rows:
        raise ValueError("plot_q_curves needs at least one row")
    num = [{k: float(v) for k, v in r.items()} for r in rows]
    states = sorted({int(r["state"]) for r in num})
    epochs = sorted({int(r["epoch"]) for r in num})
    dims = sorted({int(r.get("dim", 0)) for r in num})
    curves: dict[tuple[int, int, int], list[dict[str, float]]] = {}
    for r in num:
        curves.setdefault((int(r.get("dim", 0)), int(r["state"]), int(r["epoch"])), []).append(r)
    same = _coinciding(curves, epochs)
    everywhere = {e: f for e, f in same.items() if len(f) == len(dims) * len(states)
                  and len(set(f.values())) == 1}
    fig, axes = plt.subplots(len(dims), len(states),
                             figsize=(3.2 * len(states) + 1.6, 3.2 * len(dims)), dpi=110,
                             squeeze=False)
    cmap = plt.get_cmap("viridis")
    styles = ("-", "--", "-.", ":")
    handles: list[Any] = []
    marks: list[Any] = []  # the reference's action, once
    for i, dim in enumerate(dims):
        for ax, s in zip(axes[i], states, strict=True):
            for k, e in enumerate(epochs):
                pts = sorted(curves.get((dim, s, e), []), key=lambda r: r["action"])
                if not pts:
                    continue
                color = cmap(0.85 * k / max(1, len(epochs) - 1))  # the palest yellow is too pale
                a, q = [r["action"] for r in pts], [r["q"] for r in pts]
                label = f"epoch {e}" + (f" (= epoch {next(iter(everywhere[e].values()))})"
                                        if e in everywhere else "")
                (line,) = ax.plot(a, q, color=color, ls=styles[k % len(styles)],
                                  lw=max(0.8, 3.0 - 2.2 * k / max(1, len(epochs) - 1)),
                                  zorder=2 + k, label=label)
                pi = pts[0]["actor_action"]
                ax.plot([pi], [float(np.interp(pi, a, q))], "o", color=color, ms=4,
                        mec="k", mew=0.4, zorder=20 + k)
                if i == 0 and s == states[0]:
                    handles.append(line)
            ref = next(iter(curves.get((dim, s, epochs[0]), [])), None)
            if ref is not None:
                line = ax.axvline(ref["ref_action"], color="k", ls=(0, (1, 1)), lw=1,
                                  label="reference's action")
                marks = marks or [line]
            local = [f"epoch {e} = epoch {f[(dim, s)]}" for e, f in same.items()
                     if e not in everywhere and (dim, s) in f]
            if local:
                ax.text(0.5, 0.03, "same curve: " + ", ".join(local), fontsize=6, ha="center",
                        transform=ax.transAxes, color="0.2", zorder=40,
                        bbox={"fc": "white", "ec": "0.7", "alpha": 0.9, "pad": 1.5})
            name = names[dim] if dim < len(names) else f"dimension {dim}"
            ax.set_xlabel(f"{name} action a" + (" (others: the actor's)" if len(dims) > 1
                                                else ""))
            ax.set_title(f"state {s}", fontsize=9)
            ax.grid(alpha=0.3)
        axes[i][0].set_ylabel("Q(x, a), Q units (dots: the actor's action)")
    fig.legend(handles=[*handles, *marks], loc="center right", fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout(rect=(0.0, 0.0, 1.0 - 1.4 / fig.get_figwidth(), 1.0))
    _save(fig, path, tight=False)


def _coinciding(curves: Mapping[tuple[int, int, int], Sequence[Mapping[str, float]]],
                epochs: Sequence[int]) -> dict[int, dict[tuple[int, int], int]]:
    """Per epoch, the panels ``(dim, state)`` where its curve is an earlier epoch's (to
    ``1e-6`` of the curve's range), with that epoch: ``{epoch: {(dim, state): earlier}}``."""
    out: dict[int, dict[tuple[int, int], int]] = {}
    for (dim, s, e), pts in curves.items():
        q = np.array([r["q"] for r in sorted(pts, key=lambda r: r["action"])])
        tol = 1e-6 * max(1e-12, float(np.ptp(q)), float(np.abs(q).max()))
        for earlier in epochs:
            if earlier >= e:
                break
            other = curves.get((dim, s, earlier))
            if other is None or len(other) != len(q):
                continue
            q0 = np.array([r["q"] for r in sorted(other, key=lambda r: r["action"])])
            if float(np.abs(q - q0).max()) <= tol:
                out.setdefault(e, {})[(dim, s)] = earlier
                break
    return out


def log_tensorboard(out: Path, epoch: int, row: dict[str, Any], mean_reward: float) -> None:
    """Append one epoch's diagnostics (``diagnostics/<column>``) and its mean test reward
    (``charts/epoch_mean_reward``) to the TensorBoard log in ``<out>/tb``."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as exc:  # tensorboard is an optional extra
        raise SystemExit("--tensorboard needs the tensorboard extra: "
                         "pip install -e '.[tensorboard]'") from exc
    with SummaryWriter(str(out / "tb")) as writer:
        writer.add_scalar("charts/epoch_mean_reward", mean_reward, epoch)
        for k, v in row.items():
            if k != "epoch" and isinstance(v, float) and math.isfinite(v):
                writer.add_scalar(f"diagnostics/{k}", v, epoch)
