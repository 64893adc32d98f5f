"""Algorithm 1 of the paper on ``RegQRacing`` (the config's ``env_id``), top to bottom.

Stages, each checkpointed (atomically) into the run folder so that ``--resume`` continues after
the last finished one:

1. ``baseline``  the bot drives N_TESTING_EPISODES test episodes (Table II);
2. ``dataset``   the bot drives and its frames + reference actions are recorded;
3. ``features``  InceptionV1 (+ feature layer + control head) is fine-tuned on single frames with
                 loss (7), then frozen (the state track has no feature network: skipped);
4. ``pretrain``  the siamese actor is pretrained on the dataset's features with loss (7), momentum
                 SGD and an exponential moving average of its parameters (soft update 0.1);
5. epochs        each epoch, greedily and in this order: N_TESTING_EPISODES deterministic test
                 episodes of L_TESTING_EPISODES steps feeding the replay buffer (epoch 0 measures
                 the pretrained actor alone), N_GD_UPDATE_CRITIC Adam steps on (6) with the
                 boundary samples, N_GD_UPDATE_ACTOR Adam steps on (3)-(5). A last round of test
                 episodes measures the final actor. Within an epoch the run is also
                 checkpointed after the test episodes and after the critic phase;
6. evaluation    (not in Algorithm 1; ``eval_episodes`` > 0) the pretrained and the final actor,
                 the reference and the bot on the fixed evaluation set (``evaluation.json``).

The N test episodes of an epoch run in lockstep, so the feature network sees a batch of N frames
per step (batched inference is several times faster on a CPU than N single frames).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor
from tqdm import tqdm

import regq_agent.racing.diagnostics as diag
from regq_agent.checkpoint import CHECKPOINT, PRETRAINED, load_checkpoint, save_checkpoint
from regq_agent.cli import UsageError
from regq_agent.networks import Actor
from regq_agent.precision import resolve_device, set_precision
from regq_agent.provenance import run_record
from regq_agent.racing.actors import EnvPool
from regq_agent.racing.compat import check_compatible
from regq_agent.racing.config import RacingConfig, from_dict, to_dict
from regq_agent.racing.curve import curve_file, due_points, evaluate_points, written
from regq_agent.racing.data import (
    LabelledDataset,
    LockstepActor,
    ProposalChooser,
    TestRound,
    add_dataset_to_replay,
    collect_dataset,
    episode_seed,
    make_env,
    previous_index,
    run_bot_episodes,
    run_test_episodes,
    save_dataset,
    steering_noise,
)
from regq_agent.racing.encoders import (
    feature_dtype,
    make_actor,
    make_encoder,
    make_residual,
)
from regq_agent.racing.epoch import run_epoch
from regq_agent.racing.evaluate import EVALUATION_FILE, evaluate_run
from regq_agent.racing.replay import FeatureReplayBuffer
from regq_agent.racing.results import (
    EpisodeResult,
    episode_rows,
    read_metrics,
    summarise,
    write_results,
)
from regq_agent.racing.run_state import RunState
from regq_agent.racing.supervised import (
    DATASET_FEATURES,
    dataset_features,
    encode_dataset,
    finetune_features,
    pretrain_actor,
)
from regq_agent.racing.updates import (
    Targets,
    actor_batch,
    make_critic,
    regulariser_distance,
    regulariser_weight,
    update_actor,
    update_critic,
)
from regq_agent.report import write_report
from regq_agent.residual import ResidualActor, is_residual_state
from regq_agent.runlock import hold_run
from regq_agent.sac import Temperature
from regq_envs.atomic import atomic_write, write_csv, write_json
from regq_envs.racing.evaluation import EVALUATION_SEED

__all__ = [  # re-exported from racing.data, racing.results and racing.updates
    "CHECKPOINT", "EpisodeResult", "LabelledDataset", "LockstepActor", "Run", "RunState",
    "TestRound", "actor_batch", "add_dataset_to_replay", "collect_dataset", "episode_seed",
    "make_env", "previous_index", "read_metrics", "regulariser_distance",
    "regulariser_weight", "run_bot_episodes", "run_test_episodes",
    "steering_noise", "summarise", "train", "update_actor", "update_critic",
]

DATASET = "dataset.npz"
PLOT_EVERY_S = 60.0  # a run redraws its figures at most this often until its last publish


# ----------------------------------------------------------------------------------------------
# the whole run
# ----------------------------------------------------------------------------------------------
class Run:
    """A run folder with its networks, optimisers, replay buffer, random stream and state."""

    def __init__(self, cfg: RacingConfig, out: Path) -> None:
        self.cfg, self.out = cfg, out
        device = resolve_device(cfg.device)
        # construction order fixes the initial weights for a seed: feature net, actor, critic
        d = cfg.action_dim  # 1: steering (the paper); 2: [steer, pedal]
        self.net = make_encoder(cfg).to(device)  # FeatureNet, or the state track's encoder
        self.actor = make_actor(cfg).to(device)
        self.critic = make_critic(cfg, d).to(device)
        rec = cfg.recipe()  # a recipe's own learning rate (sac's) replaces the config's
        self.critic_opt = torch.optim.Adam(self.critic.parameters(),
                                           lr=rec.lr or cfg.critic_lr, fused=True)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=rec.lr or cfg.actor_lr,
                                          fused=True)
        # method sac: the entropy temperature, with its own Adam (the recipe's lr)
        self.temperature = Temperature(1.0) if rec.stochastic else None
        self.temperature_opt = None if self.temperature is None else torch.optim.Adam(
            self.temperature.parameters(), lr=rec.lr or cfg.actor_lr)
        for module in (self.net, self.actor, self.critic):
            set_precision(module, cfg.precision)
        self.buffer = FeatureReplayBuffer(cfg.replay_capacity, cfg.feature_width, d,
                                          feature_dtype(self.net), device=device)
        self.gen = torch.Generator().manual_seed(cfg.seed)
        self.state = RunState()
        self.acting = self.actor
        self.proposer: Actor | None = None  # ibrl: the frozen pretrained actor
        self.targets: Targets | None = None  # the recipe's target networks (tau < 1)
        self.best: dict[str, Any] | None = None  # rl_keep_best: the kept actor's state
        self.drawn_at = -math.inf  # when publish last drew the figures (perf_counter)

    def restore(self, source: Path, same_run: bool) -> None:
        """Load a checkpoint: this run's own (resume) or another run's pretrained actor."""
        ck = load_checkpoint(source)
        check_compatible(self.cfg, from_dict(ck["config"]), source, same_run=same_run)
        self.state = RunState.from_dict(ck["state"])
        self.net.load_state_dict(ck["featnet"])
        if self.state.done("features"):
            self.net.freeze()
        if is_residual_state(ck["actor"]):
            self.start_residual()
        self.actor.load_state_dict(ck["actor"])
        self._start_acting(ck.get("acting_actor") if same_run else None)
        if same_run:
            self.critic.load_state_dict(ck["critic"])
            self.critic_opt.load_state_dict(ck["critic_opt"])
            self.actor_opt.load_state_dict(ck["actor_opt"])
            self.buffer.load_state_dict(ck["buffer"])
            self.gen.set_state(ck["gen"])
            if ck.get("proposer") is not None:
                self.start_proposer(ck["proposer"])
            if ck.get("targets") is not None:
                self.start_targets(ck["targets"])
            if self.temperature is not None and self.temperature_opt is not None:
                self.temperature.load_state_dict(ck["sac"]["temperature"])
                self.temperature_opt.load_state_dict(ck["sac"]["opt"])
            self.best = ck.get("best")
            return
        if self.state.stage != "pretrain":
            raise UsageError(f"{source} is at stage {self.state.stage!r}; --init-from needs a "
                             "run that stopped right after pretraining")
        s = self.state  # a fresh run from another run's pretrained actor: its epochs restart
        self.state = RunState(stage=s.stage, bot=s.bot, timings=s.timings,
                              stage_info=s.stage_info)

    def _start_acting(self, saved: dict[str, Tensor] | None = None) -> None:
        # the acting actor drives the test episodes and gives the TD target: with
        # rl_soft_update < 1 a moving average of the learner, otherwise the learner itself
        self.acting = self.actor if self.cfg.rl_soft_update >= 1 else copy.deepcopy(self.actor)
        if self.acting is not self.actor and saved is not None:
            self.acting.load_state_dict(saved)

    def start_residual(self) -> None:
        """Method ``residual``: a :class:`~regq_agent.residual.ResidualActor` whose residual
        starts at zero, around the actor as it is now (the pretrained one) or the reference's
        action (``residual_base``), with an optimiser that moves only the residual."""
        cfg, device = self.cfg, next(self.actor.parameters()).device
        self.actor = set_precision(  # type: ignore[assignment]
            make_residual(cfg, self.actor).to(device), cfg.precision)
        self.actor_opt = torch.optim.Adam(self.actor.trainable(), lr=cfg.actor_lr, fused=True)
        self._start_acting()

    def start_proposer(self, saved: dict[str, Tensor] | None = None) -> None:
        """Method ``ibrl``: freeze a copy of the actor as it is now (the pretrained one) as
        the proposer, or load a saved one."""
        self.proposer = copy.deepcopy(self.actor).eval().requires_grad_(False)
        if saved is not None:
            self.proposer.load_state_dict(saved)

    def start_targets(self, saved: dict[str, Any] | None = None) -> None:
        """A recipe with target networks (``tau < 1``): copy the critic and the acting actor as
        they are now (before the first RL update), or load saved ones."""
        self.targets = Targets(self.critic, self.acting, self.cfg.recipe().tau)
        if saved is not None:
            self.targets.load_state_dict(saved)

    def chooser(self) -> ProposalChooser | None:
        """Method ``ibrl``'s acting rule, else ``None``."""
        return None if self.proposer is None else ProposalChooser(self.critic, self.proposer)

    def checkpoint(self, stage: str) -> None:
        """Save everything atomically to ``checkpoint.pt``, marking ``stage`` finished."""
        self.state.stage = stage
        save_checkpoint({
            "config": to_dict(self.cfg), "state": self.state.to_dict(),
            "featnet": self.net.state_dict(), "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "acting_actor": self.acting.state_dict() if self.acting is not self.actor else None,
            "critic_opt": self.critic_opt.state_dict(), "actor_opt": self.actor_opt.state_dict(),
            "buffer": self.buffer.state_dict(), "gen": self.gen.get_state(),
            "proposer": None if self.proposer is None else self.proposer.state_dict(),
            "targets": None if self.targets is None else self.targets.state_dict(),
            "best": self.best,
            "sac": None if self.temperature is None or self.temperature_opt is None else {
                "temperature": self.temperature.state_dict(),
                "opt": self.temperature_opt.state_dict()},
        }, self.out / CHECKPOINT)

    def optimisers(self) -> tuple[torch.optim.Optimizer, ...]:
        """The critic's, the actor's and (method sac) the temperature's optimiser."""
        extra = () if self.temperature_opt is None else (self.temperature_opt,)
        return (self.critic_opt, self.actor_opt, *extra)

    def actor_state(self) -> dict[str, Any]:
        """Copies of the learner's, the acting actor's and the actor optimiser's state."""
        return copy.deepcopy({
            "actor": self.actor.state_dict(), "actor_opt": self.actor_opt.state_dict(),
            "acting": self.acting.state_dict() if self.acting is not self.actor else None})

    def keep_or_restore(self, epoch: int, mean: float) -> bool:
        """``rl_keep_best``: keep the actor just tested if ``mean`` beats every earlier
        round's mean, else load the kept one back (learner, acting actor, Adam state).
        Returns whether it restored. A resumed run repeats it for an epoch only if no
        checkpoint was taken after it (the one after the critic phase carries its decision
        in ``RunState.partial_epoch``), so it decides the same."""
        st = self.state
        if st.best_mean is None or mean > st.best_mean:
            st.best_epoch, st.best_mean = epoch, mean
            self.best = self.actor_state()
            return False
        assert self.best is not None
        kept = copy.deepcopy(self.best)
        self.actor.load_state_dict(kept["actor"])
        self.actor_opt.load_state_dict(kept["actor_opt"])
        if kept["acting"] is not None:
            self.acting.load_state_dict(kept["acting"])
        return True

    def publish(self, plots: bool | None = None) -> dict[str, Any]:
        """Rewrite the run's result files from the state; returns the summary. The figures
        (fig3.png, critic_q.png: seconds each) are redrawn where ``plots`` is True, and where
        it is ``None`` once :data:`PLOT_EVERY_S` have passed since they were last drawn."""
        st, out = self.state, self.out
        now = time.perf_counter()
        draw = plots if plots is not None else now - self.drawn_at >= PLOT_EVERY_S
        if draw:
            self.drawn_at = now
        info = {**st.stage_info, "epoch_log": st.log, "explore_samples": st.explore_samples}
        summary = write_results(out, self.cfg, episode_rows(st.bot), episode_rows(st.tests),
                                st.timings, info, plot=draw)
        if st.diagnostics:
            write_csv(out / "diagnostics.csv", diag.diagnostic_columns(self.cfg.action_names),
                      st.diagnostics)
        if st.q_curves:
            write_csv(out / "critic_q.csv", tuple(st.q_curves[0]), st.q_curves)  # epoch first
        if st.q_curves and draw:
            diag.plot_q_curves(out / "critic_q.png", st.q_curves,
                               title=f"Q(x, a) of four fixed states after each epoch's updates, "
                                     f"alpha {self.cfg.alpha:g}, seed {self.cfg.seed}",
                               names=[{"steer": "steering"}.get(n, n)
                                      for n in self.cfg.action_names])
        return summary

    def timed(self, stage: str, t0: float) -> None:
        """Add the wall-clock since ``t0`` (``time.perf_counter``) to ``stage``'s timing."""
        self.state.timings[stage] = self.state.timings.get(stage, 0.0) + time.perf_counter() - t0


def train(cfg: RacingConfig, out: Path, resume: bool = False,
          init_from: Path | None = None) -> dict[str, Any]:
    """Run Algorithm 1 into ``out``; returns the summary.

    Args:
        cfg: the configuration (saved as ``config.json``).
        out: the run folder.
        resume: continue from ``out/checkpoint.pt`` (an error if the config differs).
        init_from: a run folder whose ``pretrained.pt`` (or a ``checkpoint.pt`` that stopped
            after pretraining) is reused: the alpha sweep shares baseline, dataset, features
            and pretraining; the config must match but for alpha and the epoch loop.
    """
    torch.set_num_threads(cfg.torch_threads)
    torch.set_flush_denormal(True)  # tiny activations of a fresh CNN are slow on x86 otherwise
    torch.manual_seed(cfg.seed)
    out.mkdir(parents=True, exist_ok=True)
    with hold_run(out):  # one process per run folder, for the whole run
        return _train(cfg, out, resume, init_from)


def _train(cfg: RacingConfig, out: Path, resume: bool, init_from: Path | None) -> dict[str, Any]:
    """:func:`train`'s body, run while it holds the run folder."""
    if (out / CHECKPOINT).exists() and not resume:
        raise FileExistsError(f"{out} already holds a run; pass --resume to continue it, or "
                              f"choose another --out")
    write_json(out / "config.json", {**to_dict(cfg), "run": run_record()})
    run = Run(cfg, out)
    if resume and (out / CHECKPOINT).exists():
        run.restore(out / CHECKPOINT, same_run=True)
    elif init_from is not None:
        source = Path(init_from) / PRETRAINED
        run.restore(source if source.exists() else Path(init_from) / CHECKPOINT, same_run=False)

    data = stage_supervised(run)  # 1.-4.: baseline, dataset, features, pretraining
    if cfg.stop_after_pretrain and run.state.epoch == 0 and run.state.tested_epoch is None:
        return run.publish(plots=True)
    if cfg.dataset_in_replay and run.state.dataset_in_replay is None:
        stage_dataset_in_replay(run)
    dataset = data or dataset_features(cfg, run.net, out, init_from)
    if cfg.method == "ibrl" and run.proposer is None:
        run.start_proposer()  # before any RL update: the pretrained actor
    if cfg.method == "residual" and not isinstance(run.actor, ResidualActor):
        run.start_residual()  # before any RL update: its actions are the pretrained actor's
    if cfg.recipe().tau < 1 and run.targets is None:
        run.start_targets()

    # ---- 5. greedy epochs: test episodes -> critic updates -> actor updates
    envs = [make_env(cfg) for _ in range(cfg.n_testing_episodes + cfg.explore_episodes)]
    pool = EnvPool()  # the curve points' and the evaluation set's envs and bot episodes
    try:
        for epoch in range(run.state.epoch, cfg.epochs + 1):
            mean = run_epoch(run, envs, dataset, epoch)
            summary = run.publish()
            pct, ref = 100 * mean / summary["bot_mean_return"], cfg.reference
            tqdm.write(f"epoch {epoch}: mean test reward {mean:.0f} ({pct:.1f}% of the {ref})")
            done = [m for m in cfg.curve_samples if (out / curve_file(m)).exists()]
            if due := due_points(cfg, epoch, done):  # learning-curve points (not in the paper)
                t0 = time.perf_counter()
                evaluate_points(out, cfg, due, pool)
                run.timed("curve", t0)
        summary = run.publish(plots=True)
        # ---- 6. (not in Algorithm 1) the fixed evaluation set: starts spread along the lap
        if cfg.eval_episodes and not (out / EVALUATION_FILE).exists():
            t0 = time.perf_counter()
            evaluate_run(out, cfg.eval_episodes, EVALUATION_SEED, threads=cfg.torch_threads,
                         pool=pool, reuse=written(out, cfg))  # the last curve point's actors
            run.timed("evaluation", t0)
            summary = run.publish(plots=True)
    finally:
        pool.close()
    write_json(out / "done.json", {"epochs_tested": summary["epochs_tested"],
                                   "samples": summary["samples"]})
    write_report(out, videos=cfg.report_videos)
    return summary


def stage_supervised(run: Run) -> LabelledDataset | None:
    """Stages 1-4 (each skipped once done): the bot's baseline (Table II), the supervised
    dataset, feature fine-tuning (then the backbone is frozen) and actor pretraining. Returns
    the dataset's frozen features when pretraining ran in this call."""
    cfg, out, st = run.cfg, run.out, run.state
    # ---- 1. the bot's baseline (Table II)
    if not st.done("baseline"):
        t0 = time.perf_counter()
        st.bot = [asdict(r) for r in run_bot_episodes(cfg)]
        run.timed("baseline", t0)
        run.checkpoint("baseline")
    if st.done("pretrain"):
        return None
    # ---- 2. the supervised dataset
    dataset_file = out / DATASET
    if st.done("dataset") and dataset_file.exists():
        with np.load(dataset_file) as z:
            data = {k: z[k] for k in z.files}
    else:
        t0 = time.perf_counter()
        data = collect_dataset(cfg)
        atomic_write(dataset_file, lambda f: np.savez(f, **data))
        run.timed("dataset", t0)
        if not st.done("dataset"):
            run.checkpoint("dataset")
    # ---- 3. feature fine-tuning, then the backbone is frozen (the state track has none)
    if not st.done("features"):
        t0 = time.perf_counter()
        if cfg.backbone_weights:
            run.net.load_backbone_weights(cfg.backbone_weights)
        st.stage_info["features"] = (
            finetune_features(cfg, run.net, data, run.gen) if cfg.obs == "pixels"
            else {"skipped": "obs state: no feature network"})
        run.net.freeze()
        run.timed("features", t0)
        run.checkpoint("features")
    # ---- 4. supervised actor pretraining on frozen features
    t0 = time.perf_counter()
    feats = encode_dataset(run.net, data)
    dataset = LabelledDataset.build(feats, data, feature_dtype(run.net))
    save_dataset(dataset, out / DATASET_FEATURES)
    st.stage_info["pretrain"] = (  # sac learns from scratch: its actor stays as initialised
        pretrain_actor(cfg, run.actor, feats, data, run.gen) if cfg.method != "sac"
        else {"skipped": "method sac learns from scratch, on reward alone"})
    run.timed("pretrain", t0)
    run._start_acting()
    run.checkpoint("pretrain")
    # kept beside the rolling checkpoint, so other alphas can start from this actor later
    atomic_write(out / PRETRAINED, lambda f: f.write((out / CHECKPOINT).read_bytes()))
    return dataset


def stage_dataset_in_replay(run: Run) -> None:
    """(Optional, not in Algorithm 1) the dataset's transitions seed the replay buffer."""
    t0 = time.perf_counter()
    # collected again (deterministic, seconds): the dataset file may belong to another run
    # folder (--init-from) or predate the recorded actions and rewards
    data = collect_dataset(run.cfg)
    run.state.dataset_in_replay = add_dataset_to_replay(run.buffer,
                                                        encode_dataset(run.net, data), data)
    run.timed("dataset_in_replay", t0)
    run.checkpoint(run.state.stage)
