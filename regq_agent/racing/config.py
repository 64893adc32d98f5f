"""Configuration of the racing pipeline: the dataclass, its choices and run compatibility.

Every field carries a one-line help text (``field(metadata={"help": ...})``) that
:func:`regq_agent.racing.config_cli.build_parser` turns into ``--help``. Table I's names are
given in brackets. The named presets live in :mod:`regq_agent.racing.presets`, the command
line and JSON in :mod:`regq_agent.racing.config_cli`.

>>> cfg = RacingConfig()
>>> cfg.gamma, cfg.actor_hidden, cfg.action_dim
(0.9, (2002, 2002), 1)
>>> from_dict(to_dict(cfg)) == cfg
True
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from regq_agent.cli import option
from regq_agent.peers import CRITIC_TARGETS, METHODS, PEER_RECIPES, RECIPES, Recipe, recipe
from regq_agent.precision import PRECISIONS
from regq_agent.racing.choices import (
    ACTION_NAMES,
    BOUNDARY_MODES,
    CONTROLS,
    CRITIC_FORMS,
    ENV_IDS,
    OBS,
    REFERENCES,
    RHO_FORMS,
    SCHEDULES,
    STATE_DIM,
    WEIGHT_FORMS,
)

__all__ = ["RacingConfig", "from_dict", "to_dict"]

_f = option


@dataclass(frozen=True)
class RacingConfig:
    """Everything a racing run needs (Algorithm 1 and Table I); see the presets."""

    # --- run ---------------------------------------------------------------------------------
    preset: str = _f("cpu", "name of the preset these values started from (recorded in results)")
    seed: int = _f(0, "seed for torch, numpy and the env")
    torch_threads: int = _f(2, "torch intra-op threads (CPU)")
    device: str = _f("cpu", "torch device for training: 'cpu', 'cuda' or 'auto'")
    precision: str = _f(
        "fp32", "matmul precision of the feature network, actor and critic (not in the paper): "
        "fp32; bf16 (autocast: bfloat16 matmuls and convolutions, float32 weights, gradients "
        "and optimizer state); auto (bf16 where the CPU has AMX-BF16 or AVX512-BF16)"
    )

    # --- environment -------------------------------------------------------------------------
    track: str = _f("default", "track name in assets/tracks or path to a track file")
    dataset_id: str = _f(
        "", "read the supervised dataset from this local Minari dataset (recorded with python "
        "-m regq_envs.dataset on this run's env) instead of recording it ('' = record)"
    )
    image_size: int = _f(96, "env observation side in pixels (square RGB frames)")
    steer_range: float = _f(
        1.0, "fraction of full lock the agent's action +-1 means (paper: the whole lock)"
    )
    bot_steer_limit: float = _f(
        0.25, "fraction of full lock the bot (reference and baseline) may use (paper: 0.25)"
    )
    env_id: str = _f(
        "RegQRacing-v1", "racing env version: RegQRacing-v1 (the benchmark's: wrong-way steps "
        "earn nothing) or RegQRacing-v0 (the paper's task, where they earn their speed)"
    )
    control: str = _f(
        "steer", "what the agent's action drives: steer (1-d, the bot works the pedals; the "
        "paper's) or steer_pedals (2-d [steer, pedal], pedal > 0 throttle, < 0 brake; a "
        "deviation)"
    )
    reference: str = _f(
        "bot", "the env's reference actor (labels, regulariser, baseline): bot (the paper's "
        "reference, the shipped Simplix-style bot), cautious or novice (imperfect references)"
    )
    feature_input_size: int = _f(96, "side frames are resized to for GoogLeNet (>= 15)")
    n_bot_episodes: int = _f(5, "episodes of the bot baseline (Table II: 5)")

    # --- supervised stage --------------------------------------------------------------------
    dataset_size: int = _f(6000, "supervised dataset states driven by the bot (paper: a few 1000)")
    dataset_episode_steps: int = _f(3000, "episode length while collecting the dataset")
    dataset_steer_noise: float = _f(
        0.04, "std of Gaussian noise on the bot's executed steering while recording, action "
        "units (0.04 of the whole lock = 1.8 deg; not in the paper)"
    )
    dataset_pedal_noise: float = _f(
        0.0, "std of Ornstein-Uhlenbeck noise on the bot's executed pedal while recording, "
        "action units, with --control steer_pedals (same correlation time; not in the paper)"
    )
    dataset_noise_corr_s: float = _f(
        1.0, "correlation time of that noise (Ornstein-Uhlenbeck), seconds; 0: white noise"
    )
    finetune_epochs: int = _f(3, "feature-net fine-tuning epochs over the dataset (not in paper)")
    finetune_batch_size: int = _f(32, "images per fine-tuning step (not in the paper)")
    finetune_optimizer: str = _f("adam", "fine-tuning optimiser: 'sgd' (momentum 0.9) or 'adam'")
    finetune_lr: float = _f(3e-4, "fine-tuning learning rate (paper: supervised lr 1e-4)")
    backbone_weights: str | None = _f(
        None, "torchvision googlenet state-dict file for the backbone; none: train from scratch"
    )
    pretrain_steps: int = _f(2000, "actor pretraining steps (momentum SGD, loss (7); not in paper)")
    supervised_lr: float = _f(1e-4, "supervised learning rate (Table I: 1e-4)")
    supervised_momentum: float = _f(0.9, "supervised momentum (Table I: 0.9)")
    soft_update: float = _f(0.1, "soft update coefficient for parameter smoothing (Table I: 0.1)")
    supervised_eps: float = _f(1e-2, "epsilon of loss (7) (paper: 1e-2)")
    stop_after_pretrain: bool = _f(False, "stop after actor pretraining (no RL epochs)")
    tensorboard: bool = _f(
        False, "also log the per-epoch diagnostics to TensorBoard in <run>/tb (tensorboard extra)"
    )
    eval_episodes: int = _f(
        0, "after the last test round, drive the pretrained and the final actor beside the "
        "reference and the bot on this many episodes of the fixed evaluation set (starts spread "
        "along the lap; evaluation.json, CIs over this run's episodes); 0: none (not in the "
        "paper)"
    )
    curve_samples: tuple[int, ...] = _f(
        (), "learning-curve points: when the samples learned from first reach each of these "
        "(after that epoch's updates), the acting actor drives the fixed evaluation set "
        "(eval_episodes, else 10; curve_<N>.json and curve.csv); none by default"
    )
    report_videos: bool = _f(
        True, "the run's closing report.html gets videos of the last round's best and worst "
        "test episode (not in the paper)"
    )

    # --- reinforcement stage (Algorithm 1) ---------------------------------------------------
    epochs: int = _f(
        10, "NUM_EPOCHS of updates; epochs + 1 test rounds (epoch 0: the pretrained actor)"
    )
    n_testing_episodes: int = _f(5, "[N_TESTING_EPISODES] test episodes per epoch (Table I: 5)")
    l_testing_episodes: int = _f(
        3000, "[L_TESTING_EPISODES] steps per test episode (Table I: 3000)"
    )
    n_gd_update_critic: int = _f(
        1500, "[N_GD_UPDATE_CRITIC] critic steps per epoch (Table I: 12500)"
    )
    n_gd_update_actor: int = _f(1500, "[N_GD_UPDATE_ACTOR] actor steps per epoch (Table I: 12500)")
    actor_lr: float = _f(1e-4, "actor Adam learning rate (Table I: 1e-4)")
    critic_lr: float = _f(1e-5, "critic Adam learning rate (Table I: 1e-5)")
    gamma: float = _f(0.9, "discount factor gamma (Table I: 0.9)")
    reward_scale: float = _f(1.0, "factor on rewards in the TD target (> 0; paper: 1)")
    alpha: float = _f(0.25, "regularisation weight alpha of eq. (4) (paper's best: 0.25)")
    rho_eps: float = _f(1e-4, "epsilon of rho, eq. (8) (paper: 1e-4)")
    boundary_augmentation: bool = _f(True, "add critic samples Q(x, -1) = Q(x, 1) = 0")
    boundary_mode: str = _f(
        "corners", "boundary actions for d > 1: corners ((-1, ..., -1) and (1, ..., 1), the "
        "paper's), per_dimension (each dimension at -1 and +1 with the others at the stored "
        "action; 2d samples per state, a deviation) or off; all three but off agree for d = 1"
    )
    dataset_in_replay: bool = _f(
        False, "not in Algorithm 1: the dataset's transitions (bot + steering noise, with their "
        "rewards and bot labels) fill the replay buffer before epoch 0, so the critic sees "
        "actions other than the actor's own and the actor's imitation term sees the bot's states"
    )
    # --- options of the RL stage that test why it helps or hurts (defaults: the paper's) ------
    rho_form: str = _f(
        "paper", "regulariser distance: 'paper' (eq. 8, ||pi-ref||^2 / (||ref||^2 + rho_eps)), "
        "'l2' (||pi-ref||^2, the Sec. III-D form) or 'loss7' (eq. 7's relative L1, "
        "supervised_eps); l2 and loss7 are deviations on the racing task"
    )
    weight_form: str = _f(
        "q_ref", "regulariser weight w(x): 'q_ref' (eq. 4, Q(x, ref)), 'clamped' "
        "(max(0, Q(x, ref)), Sec. III-D) or 'constant' (w = 1, a deviation: plain imitation)"
    )
    boundary_weight: float = _f(
        1.0, "weight of the boundary samples Q(x, +-1) = 0 in the critic loss (paper: 1; "
        "0 drops them like --no-boundary-augmentation)"
    )
    critic_warmup_steps: int = _f(
        0, "extra critic steps before the first actor step (a deviation; paper: 0)"
    )
    actor_dataset_share: float = _f(
        0.0, "share of every actor batch drawn from the supervised dataset, with the bot's "
        "labels (DAgger-style aggregation, a deviation; paper: 0)"
    )
    actor_lr_warmup_steps: int = _f(
        0, "actor steps over which its Adam lr rises linearly from 0 (a deviation; paper: 0)"
    )
    rl_soft_update: float = _f(
        1.0, "EMA coefficient of the acting actor during the RL stage: after each actor step "
        "acting <- (1 - c) acting + c learner (1: none, the paper; a deviation otherwise)"
    )
    explore_episodes: int = _f(
        0, "extra episodes per epoch, beside the test episodes, with Ornstein-Uhlenbeck noise "
        "on the actor's steering, stored in the replay only (a deviation; paper: 0)"
    )
    explore_steer_noise: float = _f(
        0.04, "std of the exploration episodes' steering noise, action units"
    )
    critic_layer_norm: bool = _f(
        False, "layer normalisation after each hidden layer of the critic (a deviation)"
    )
    horizon_s: float | None = _f(
        None, "discount matched to the control rate: gamma = exp(-0.05 s / horizon_s) per env "
        "step (5 s gives 0.990; a deviation); none: gamma (Table I's 0.9 per step, a 0.5 s "
        "horizon at 20 Hz)"
    )
    action_repeat: int = _f(
        1, "env steps per decision: the actor's action is held for k steps, the critic learns "
        "on decisions with the k rewards summed and gamma^k in the TD target (paper: 1)"
    )
    critic_form: str = _f(
        "q", "'q' (the paper's Q(x, a)) or 'advantage' (a deviation: Q = V(x) + dt A(x, a) with "
        "A(x, pi(x)) = 0 and dt = action_repeat x 0.05 s, Tallec, Blier and Ollivier 2019)"
    )
    n_step: int = _f(
        1, "decisions per TD target: sum of n discounted rewards plus gamma^n Q, cut at episode "
        "ends (paper: 1)"
    )
    critic_ensemble: int = _f(
        1, "critics trained on one shared target (paper: 1); the actor climbs their mean"
    )
    critic_target: str = _f(
        "single", "the TD target's Q at the next state: 'single' (the paper's) or 'min_pair' "
        "(min over a random pair of the ensemble, as REDQ and IBRL; needs critic_ensemble >= 2)"
    )
    ibrl_critics: int = _f(
        2, "IBRL's published critic ensemble: 2 (its code's twin critics for image "
        "observations, the min of both; the default) or 5-10 (its critics for state "
        "observations: the TD target's min over a random pair, the actor climbing the min of all)"
    )
    peer_recipe: str = _f(
        "published", "td3bc, qfilter, ibrl: 'published' (each method's own critic and rules, "
        "regq_agent.peers.RECIPES) or 'shared' (the paper's critic for every method, the old "
        "peers table). Default published so that --method names the method as its paper has "
        "it; regq and dagger are the same under both"
    )
    rl_keep_best: bool = _f(
        False, "after each test round, keep the actor only if its round's mean beats every "
        "earlier round's; otherwise restore the best-tested actor (learner, acting actor and "
        "their Adam state) before the epoch's updates; the critic and replay keep everything "
        "(a deviation; paper: off)"
    )
    schedule: str = _f(
        "rounds", "when the RL steps run: rounds (Algorithm 1: a round's episodes, then its "
        "critic steps, then its actor steps) or online (the same steps spread over the round, "
        "between chunks of 10 env steps, as TD3 and SAC run; a deviation; method sac always)")
    method: str = _f(
        "regq", "the actor's learning rule: regq (the paper's eq. (4)), or a peer method "
        "(regq_agent.peers): dagger (regression on the aggregated labelled states, no "
        "critic), td3bc, qfilter (BC weight alpha), ibrl (the frozen pretrained actor "
        "proposes beside the RL actor; the critic picks), residual (TD3 on a bounded residual "
        "around the frozen pretrained actor), sac (from scratch, reward only; obs state)"
    )
    td3bc_lambda: float = _f(2.5, "TD3+BC's lambda (Fujimoto and Gu 2021: 2.5)")
    residual_bound: float = _f(0.3, "method residual: the largest |a - pi_BC(x)| per action "
                               "dimension, action units, in (0, 2]")
    residual_base: str = _f("pretrained", "method residual refines: 'pretrained' (the frozen "
                            "pretrained actor) or 'reference' (its action, carried after the "
                            "state: a diagnostic; obs state)")
    batch_size: int = _f(64, "replay samples per critic/actor step (not in the paper)")
    replay_capacity: int = _f(100_000, "replay buffer capacity in steps (not in the paper)")

    # --- networks (Fig. 2, Table I) ----------------------------------------------------------
    feature_dim: int = _f(1001, "width of the feature layer after the 1001 logits (paper: 1001)")
    actor_hidden: tuple[int, ...] = _f((2002, 2002), "actor FC1, FC2 sizes (Table I: 2002 2002)")
    critic_hidden: tuple[int, ...] = _f((2005, 2005), "critic FC1, FC2 sizes (Table I: 2005 2005)")
    actor_layer_norm: bool = _f(False, "layer normalisation after each hidden layer of the "
                                "actor (a deviation)")
    # --- observation: the paper's frames, or the env's state vector (the state track) ----------
    obs: str = _f(
        "pixels", "what the agent reads: pixels (the paper's: InceptionV1 features of the frame "
        "and the previous one) or state (the env's 9-number state vector, no feature network; "
        "given on the command line it brings the state track's widths, presets.STATE_DEFAULTS)"
    )
    state_history: int = _f(
        1, "obs state: the last k states the actor and critic read (1: the current one; 2: "
        "the paper's pair, as states); an episode's first state stands in for those before it"
    )
    state_history_actions: bool = _f(False, "obs state: also the k actions before those "
                                     "states (zeros before an episode)")

    def __post_init__(self) -> None:
        # tuples may arrive as lists (JSON, argparse)
        for name in ("actor_hidden", "critic_hidden", "curve_samples"):
            value = getattr(self, name)
            if not isinstance(value, tuple):
                object.__setattr__(self, name, tuple(value))
        problems = [
            f"{f.name} must be finite, got {v!r}" for f in dataclasses.fields(self)
            if isinstance(v := getattr(self, f.name), float) and not math.isfinite(v)
        ]
        positive_ints = (
            "torch_threads", "image_size", "n_bot_episodes", "dataset_size",
            "dataset_episode_steps", "finetune_batch_size", "epochs", "n_testing_episodes",
            "l_testing_episodes", "batch_size", "replay_capacity", "feature_dim",
        )  # fmt: skip
        for name in positive_ints:
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                problems.append(f"{name} must be an int >= 1, got {v!r}")
        positive = (
            "supervised_lr", "actor_lr", "critic_lr", "finetune_lr", "supervised_eps", "rho_eps",
            "reward_scale",
        )  # fmt: skip
        for name in positive:
            v = getattr(self, name)
            if not isinstance(v, int | float) or not v > 0:
                problems.append(f"{name} must be > 0, got {v!r}")
        for name in ("steer_range", "bot_steer_limit"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not 0 < v <= 1:
                problems.append(f"{name} must be in (0, 1] (a fraction of full lock), got {v!r}")
        for name in ("supervised_momentum", "soft_update", "gamma"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not 0 <= v <= 1:
                problems.append(f"{name} must be in [0, 1], got {v!r}")
        for name in ("seed", "critic_warmup_steps", "actor_lr_warmup_steps", "explore_episodes",
                     "eval_episodes", "finetune_epochs", "pretrain_steps", "n_gd_update_critic",
                     "n_gd_update_actor"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                problems.append(f"{name} must be an int >= 0, got {v!r}")
        problems += self._choice_problems() + self._critic_problems()
        if problems:
            raise ValueError("invalid RacingConfig: " + "; ".join(problems))

    def _choice_problems(self) -> list[str]:
        """The named choices, shares and non-negative weights that are out of range."""
        problems: list[str] = []
        for name, allowed in (("env_id", ENV_IDS), ("control", CONTROLS),
                              ("reference", REFERENCES), ("boundary_mode", BOUNDARY_MODES),
                              ("weight_form", WEIGHT_FORMS), ("rho_form", RHO_FORMS),
                              ("schedule", SCHEDULES)):
            if getattr(self, name) not in allowed:
                problems.append(f"{name} must be one of {', '.join(allowed)}, got "
                                f"{getattr(self, name)!r}")
        if self.method not in METHODS:
            problems.append(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        elif self.method == "sac" and self.obs != "state":
            problems.append("method sac runs on obs 'state' (from pixels: the sac command)")
        if self.schedule == "online" and (self.rl_keep_best or self.critic_warmup_steps):
            problems.append("schedule 'online' has no round boundary for rl_keep_best or "
                            "critic_warmup_steps")
        if isinstance(self.residual_bound, bool) or not (
                isinstance(self.residual_bound, int | float) and 0 < self.residual_bound <= 2):
            problems.append(f"residual_bound must be in (0, 2], got {self.residual_bound!r}")
        if not isinstance(self.actor_dataset_share, int | float) or not (
                0 <= self.actor_dataset_share < 1):
            problems.append(f"actor_dataset_share must be in [0, 1), got "
                            f"{self.actor_dataset_share!r}")
        if not isinstance(self.rl_soft_update, int | float) or not 0 < self.rl_soft_update <= 1:
            problems.append(f"rl_soft_update must be in (0, 1], got {self.rl_soft_update!r}")
        for name in ("alpha", "dataset_steer_noise", "dataset_pedal_noise",
                     "dataset_noise_corr_s", "boundary_weight",
                     "explore_steer_noise", "td3bc_lambda"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not v >= 0:
                problems.append(f"{name} must be >= 0, got {v!r}")
        if not isinstance(self.feature_input_size, int) or self.feature_input_size < 15:
            problems.append(
                f"feature_input_size must be an int >= 15, got {self.feature_input_size!r}"
            )
        if self.finetune_optimizer not in ("sgd", "adam"):
            problems.append(
                f"finetune_optimizer must be 'sgd' or 'adam', got {self.finetune_optimizer!r}"
            )
        for name in ("actor_hidden", "critic_hidden"):
            v = getattr(self, name)
            if not v or any(not isinstance(h, int) or h < 1 for h in v):
                problems.append(f"{name} must be one or more ints >= 1, got {v!r}")
        points = self.curve_samples
        if any(isinstance(m, bool) or not isinstance(m, int) or m < 1 for m in points) or list(
                points) != sorted(set(points)):
            problems.append(f"curve_samples must be increasing ints >= 1, got {points!r}")
        if self.device not in ("cpu", "cuda", "auto") and not self.device.startswith("cuda:"):
            problems.append(f"device must be 'cpu', 'cuda[:N]' or 'auto', got {self.device!r}")
        problems += self._obs_problems()
        if self.precision not in PRECISIONS:
            problems.append(f"precision must be one of {', '.join(PRECISIONS)}, "
                            f"got {self.precision!r}")
        return problems

    def _obs_problems(self) -> list[str]:
        """The observation options out of range, or the state track with what it lacks."""
        k = self.state_history
        if self.obs not in OBS:
            return [f"obs must be one of {', '.join(OBS)}, got {self.obs!r}"]
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            return [f"state_history must be an int >= 1, got {k!r}"]
        if self.obs == "pixels" and (k > 1 or self.state_history_actions):
            return ["state_history and state_history_actions need obs 'state'"]
        if self.residual_base not in ("pretrained", "reference"):
            return [f"residual_base must be pretrained or reference, not {self.residual_base!r}"]
        if self.residual_base == "reference" and (self.obs, self.method) != ("state", "residual"):
            return ["residual_base 'reference' needs method residual and obs 'state'"]
        return [f"obs 'state' has no {name} (it records its own dataset and has no backbone)"
                for name in ("dataset_id", "backbone_weights")
                if self.obs == "state" and getattr(self, name)]

    @property
    def feature_width(self) -> int:
        """``F``, one step's features as the actor, critic and replay read them:
        ``feature_dim`` (pixels) or ``k S`` (state, ``S`` = :attr:`state_width`), plus ``k d``
        with ``state_history_actions``."""
        if self.obs == "pixels":
            return self.feature_dim
        return self.state_history * (self.state_width
                                     + self.action_dim * self.state_history_actions)

    @property
    def state_width(self) -> int:
        """``S``, one observed state's width: STATE_DIM, plus ``d`` where the observation
        carries the reference's action (``residual_base`` "reference")."""
        return STATE_DIM + self.action_dim * (self.residual_base == "reference")

    @property
    def action_dim(self) -> int:
        """``d``, the width of the agent's action: 1 (steer) or 2 ([steer, pedal])."""
        return len(ACTION_NAMES[self.control])

    def recipe(self) -> Recipe:
        """The critic and rules ``method`` trains with (:func:`regq_agent.peers.recipe` of
        ``peer_recipe``, ``critic_ensemble``, ``critic_target`` and ``ibrl_critics``)."""
        return recipe(self.method, self.peer_recipe, self.critic_ensemble, self.critic_target,
                      self.ibrl_critics)

    @property
    def action_names(self) -> tuple[str, ...]:
        """The action dimensions' names, ``d`` of them (``("steer",)``, ``("steer", "pedal")``)."""
        return ACTION_NAMES[self.control]
    def _critic_problems(self) -> list[str]:
        """The critic options (horizon, decision interval, n-step, ensemble) out of range."""
        problems: list[str] = []
        if self.horizon_s is not None and (
                not isinstance(self.horizon_s, int | float) or not self.horizon_s > 0):
            problems.append(f"horizon_s must be > 0 seconds or None, got {self.horizon_s!r}")
        for name in ("action_repeat", "n_step", "critic_ensemble"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                problems.append(f"{name} must be an int >= 1, got {v!r}")
        if (isinstance(self.ibrl_critics, bool) or not isinstance(self.ibrl_critics, int)
                or self.ibrl_critics < 2):
            problems.append(f"ibrl_critics must be an int >= 2, got {self.ibrl_critics!r}")
        if self.critic_form not in CRITIC_FORMS:
            problems.append(f"critic_form must be one of {CRITIC_FORMS}, got "
                            f"{self.critic_form!r}")
        if self.critic_target not in CRITIC_TARGETS:
            problems.append(f"critic_target must be one of {CRITIC_TARGETS}, got "
                            f"{self.critic_target!r}")
        elif self.critic_target == "min_pair" and self.critic_ensemble == 1:
            problems.append("critic_target 'min_pair' needs critic_ensemble >= 2")
        if self.action_repeat > 1 and self.dataset_in_replay:
            problems.append("action_repeat > 1 learns on held actions; the dataset's bot "
                            "actions are not held, so dataset_in_replay must be off")
        if self.peer_recipe not in PEER_RECIPES:
            problems.append(f"peer_recipe must be one of {PEER_RECIPES}, got "
                            f"{self.peer_recipe!r}")
        if self.critic_form == "advantage" and (self.critic_ensemble > 1 or (
                self.peer_recipe == "published" and self.method in RECIPES)):
            problems.append("critic_form 'advantage' trains one critic: it needs "
                            "critic_ensemble 1 and no published peer recipe")
        return problems

    def replace(self, **changes: Any) -> RacingConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of all fields (tuples become lists), for JSON and checkpoints."""
        return to_dict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RacingConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ``ValueError``."""
        return from_dict(data, cls)


# ------------------------------------------------------------------------------ dict / JSON
def to_dict(config: RacingConfig) -> dict[str, Any]:
    """Plain dict of all fields (tuples become lists), for JSON and checkpoints."""
    return {
        f.name: list(v) if isinstance(v := getattr(config, f.name), tuple) else v
        for f in dataclasses.fields(config)
    }


def from_dict(data: dict[str, Any], cls: type[RacingConfig] = RacingConfig) -> RacingConfig:
    """Inverse of :func:`to_dict`; unknown keys raise ``ValueError``, missing keys get defaults
    (but a missing ``env_id`` is ``RegQRacing-v0``, the env of every run saved before the field).

    A run's ``config.json`` also holds its provenance under ``"run"``, which is skipped.
    """
    data = {k: v for k, v in data.items() if k != "run"}
    # a config saved before env_id was a field ran the only env there was then, v0
    data.setdefault("env_id", "RegQRacing-v0")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"unknown {cls.__name__} fields: {unknown}")
    return cls(**data)
