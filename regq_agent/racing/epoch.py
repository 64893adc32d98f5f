"""One epoch of the racing trainer (:func:`run_epoch`) and its diagnostics row.

Algorithm 1's epoch: the test episodes feed the replay buffer, then the critic's steps, then
the actor's. Method ``sac`` has no phases: its updates
(:func:`regq_agent.racing.updates.update_sac`) run inside the round, while its policy's draws
collect the round's episodes (:class:`OnlineUpdates`), as its recipe has them.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch

import regq_agent.racing.diagnostics as diag
from regq_agent.critics import step_discount
from regq_agent.networks import Actor, Critic
from regq_agent.racing.config import RacingConfig
from regq_agent.racing.curve import samples_per_round
from regq_agent.racing.data import LabelledDataset, TestRound, run_test_episodes
from regq_agent.racing.replay import FeatureReplayBuffer
from regq_agent.racing.results import episode_rows
from regq_agent.racing.updates import (
    regulariser_distance,
    regulariser_weight,
    update_actor,
    update_critic,
    update_sac,
)
from regq_agent.residual import ResidualActor

if TYPE_CHECKING:
    from regq_agent.racing.greedy import Run

__all__ = ["DIAG_BATCH", "measure_epoch", "run_epoch"]

DIAG_BATCH = 1024  # replay rows the per-epoch diagnostics are measured on


class OnlineUpdates:
    """A round's RL steps while its episodes run (``run_test_episodes``'s ``online``): method
    ``sac``'s (:func:`~regq_agent.racing.updates.update_sac`, ``updates_per_sample`` per new
    sample, none until the buffer holds a batch), or with ``schedule`` "online" any other
    method's: after each chunk, the critic steps and then the actor steps that bring the
    round's totals to ``N_GD_UPDATE_CRITIC`` and ``N_GD_UPDATE_ACTOR // actor_every`` times
    the share of the round's samples stored so far (so a round takes Algorithm 1's steps, in
    another order). :meth:`stats` gives the round's means and the seconds they took."""

    def __init__(self, run: Run, epoch: int, dataset: LabelledDataset | None = None) -> None:
        self.run, self.epoch, self.dataset = run, epoch, dataset  # dataset: actor batches' rows
        self.samples, self.seconds = 0, 0.0
        self.per_round = samples_per_round(run.cfg)
        self.done = {"critic": 0, "actor": 0, "sac": 0}
        self.sums: dict[str, float] = {}
        self.last: dict[str, float] = {}

    def _add(self, name: str, steps: int, values: dict[str, float]) -> None:
        self.done[name] += steps
        for k, v in values.items():
            if isinstance(v, float) and not math.isnan(v):
                self.sums[k] = self.sums.get(k, 0.0) + steps * v
        self.last.update(values)

    def __call__(self, samples: int) -> None:
        run, cfg = self.run, self.run.cfg
        self.samples += samples
        if len(run.buffer) < cfg.batch_size:
            return
        t0 = time.perf_counter()
        if run.temperature is not None:
            n = round((cfg.recipe().updates_per_sample or 1.0) * samples)
            self._add("sac", n, update_sac(cfg, run.actor, run.critic, run.temperature,
                                           run.buffer, run.optimisers(), run.gen, n,
                                           run.targets, progress=False))
        else:
            share = min(1.0, self.samples / self.per_round)
            n_c = math.floor(share * cfg.n_gd_update_critic) - self.done["critic"]
            n_a = math.floor(share * (cfg.n_gd_update_actor // cfg.recipe().actor_every)
                             ) - self.done["actor"]
            loss = update_critic(cfg, run.critic, run.acting, run.buffer, run.critic_opt,
                                 run.gen, n_c, run.proposer, targets=run.targets,
                                 step0=self.done["critic"], progress=False)
            self._add("critic", n_c, {"critic_loss": loss})
            self._add("actor", n_a, update_actor(
                cfg, run.actor, run.critic, run.buffer, run.actor_opt, run.gen, self.dataset,
                run.acting, self.epoch * cfg.n_gd_update_actor + self.done["actor"],
                run.targets, steps=n_a, progress=False))
        self.seconds += time.perf_counter() - t0

    def stats(self) -> dict[str, float]:
        """The round's step-weighted mean losses and Qs, its steps and their seconds
        (``critic_s``), and method sac's last temperature."""
        steps = {"critic_loss": self.done["critic"] or self.done["sac"],
                 "actor_q": self.done["actor"] or self.done["sac"],
                 "reg": self.done["actor"], "entropy": self.done["sac"]}
        out = {k: v / max(1, steps.get(k, 1)) for k, v in self.sums.items()}
        if "sac_alpha" in self.last:
            out["sac_alpha"] = self.last["sac_alpha"]
        return {**out, "online_critic_steps": self.done["critic"] or self.done["sac"],
                "online_actor_steps": self.done["actor"] or self.done["sac"],
                "critic_s": self.seconds}


def measure_epoch(cfg: RacingConfig, epoch: int, actor: Actor, critic: Critic,
                  buffer: FeatureReplayBuffer, dataset: LabelledDataset,
                  round_: TestRound) -> dict[str, float]:
    """The ``diagnostics.csv`` row of ``epoch`` (see :mod:`regq_agent.racing.diagnostics`)."""
    gen = torch.Generator().manual_seed(cfg.seed * 1000 + epoch)  # not the training stream
    row = diag.epoch_diagnostics(
        buffer.sample(DIAG_BATCH, gen), actor, critic,
        gamma=step_discount(cfg.gamma, cfg.horizon_s),
        reward_scale=cfg.reward_scale, alpha=cfg.alpha,
        weight=lambda q: regulariser_weight(cfg, q),
        distance=lambda pi, ref: regulariser_distance(cfg, pi, ref),
        dataset_loss7=dataset.loss7(actor, cfg.supervised_eps), names=cfg.action_names)
    return {"epoch": epoch, **row, "mean_abs_action": round_.mean_abs_action,
            "mean_abs_ref": round_.mean_abs_ref, **round_.per_dimension}


def _test_round(run: Run, envs: list[gym.Env], dataset: LabelledDataset, epoch: int) -> None:
    """:func:`run_epoch`'s test episodes into the buffer (with the updates inside them under
    ``schedule`` "online" and for method sac), recorded and checkpointed."""
    cfg, st = run.cfg, run.state
    t0 = time.perf_counter()
    online = None
    if (cfg.schedule == "online" or run.temperature is not None) and epoch < cfg.epochs:
        online = OnlineUpdates(run, epoch, dataset)
    round_ = run_test_episodes(cfg, envs, run.net, run.acting, run.buffer, epoch,
                               run.chooser(), online)
    st.tests.extend(asdict(r) for r in round_.results)
    st.rounds[epoch] = {k: v for k, v in asdict(round_).items() if k != "results"}
    if online is not None:  # the updates ran inside the round: their means
        st.rounds[epoch]["online"] = online.stats()
    if st.probe_states is None:  # fixed states for the Q(x, a) plot
        st.probe_states = diag.pick_probe_states(
            run.buffer.sample(DIAG_BATCH, torch.Generator().manual_seed(cfg.seed)))
    st.tested_epoch = epoch
    run.timed("epochs", t0)
    run.checkpoint("epochs")  # the episodes are in the buffer: a kill now loses nothing
    run.publish()


def run_epoch(run: Run, envs: list[gym.Env], dataset: LabelledDataset, epoch: int) -> float:
    """One epoch of Algorithm 1: test episodes (skipped if already in the buffer), critic
    updates (skipped if checkpointed already), actor updates (none after the last test
    round), diagnostics; returns the epoch's mean test reward. The run is checkpointed after
    the test episodes, after the critic phase and at the end."""
    cfg, st = run.cfg, run.state
    t0 = time.perf_counter()
    if st.tested_epoch != epoch:
        _test_round(run, envs, dataset, epoch)
    info = dict(st.rounds.get(epoch, {"explore_steps": 0, "mean_abs_action": math.nan,
                                      "mean_abs_ref": math.nan}))
    online_stats = info.pop("online", None)
    round_ = TestRound([r for r in episode_rows(st.tests) if r.epoch == epoch], **info)
    t_test = time.perf_counter() - t0
    t0 = time.perf_counter()
    partial = st.partial_epoch
    if partial is not None and partial["epoch"] == epoch:
        # resumed after this epoch's critic phase was checkpointed: the keep-best decision
        # and the critic steps are in the checkpoint already
        entry: dict[str, Any] = dict(partial)
    else:
        entry = {"epoch": epoch, "test_s": t_test, "mean_reward": float(
            np.mean([r.total_reward for r in round_.results]))}
        if not math.isnan(round_.il_share):
            entry["ibrl_il_share"] = round_.il_share
        if cfg.rl_keep_best:
            entry["restored"] = run.keep_or_restore(epoch, entry["mean_reward"])
            entry["kept_epoch"] = st.best_epoch
        if online_stats is not None:  # the updates ran inside the round (schedule online)
            entry.update(online_stats)
        elif epoch < cfg.epochs:  # the last round only measures the final actor
            t1 = time.perf_counter()
            warmup = cfg.critic_warmup_steps if epoch == 0 else 0
            entry["critic_loss"] = update_critic(cfg, run.critic, run.acting, run.buffer,
                                                 run.critic_opt, run.gen,
                                                 cfg.n_gd_update_critic + warmup, run.proposer,
                                                 targets=run.targets)
            entry["critic_s"] = time.perf_counter() - t1
            st.partial_epoch = dict(entry)
            run.timed("epochs", t0)
            t0 = time.perf_counter()
            run.checkpoint("epochs")  # a kill in the actor phase loses only that phase
    if epoch < cfg.epochs and online_stats is None:
        t2 = time.perf_counter()
        entry.update(update_actor(cfg, run.actor, run.critic, run.buffer, run.actor_opt,
                                  run.gen, dataset, run.acting, epoch * cfg.n_gd_update_actor,
                                  run.targets))
        entry["actor_s"] = time.perf_counter() - t2
    if epoch < cfg.epochs and isinstance(run.acting, ResidualActor):  # how far it has moved
        b = run.buffer.sample(DIAG_BATCH, torch.Generator().manual_seed(cfg.seed))
        entry["residual_abs"] = run.acting.mean_abs_residual(b.feat, b.prev_feat)
    st.partial_epoch = None
    st.log.append(entry)
    row = measure_epoch(cfg, epoch, run.acting, run.critic, run.buffer, dataset, round_)
    row.update({k: entry[k] for k in diag.TRAINING_COLUMNS if k in entry})
    st.diagnostics.append(row)
    assert st.probe_states is not None
    st.q_curves += [{"epoch": epoch, **r} for r in
                    diag.q_curves(run.critic, run.acting, st.probe_states)]
    if cfg.tensorboard:
        diag.log_tensorboard(run.out, epoch, row, entry["mean_reward"])
    run.timed("epochs", t0)
    st.explore_samples = sum(r["explore_steps"] for r in st.rounds.values())
    st.epoch = epoch + 1
    run.checkpoint("epochs")
    return entry["mean_reward"]
