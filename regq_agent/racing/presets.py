"""The named presets of the racing pipeline (``--preset``).

Presets:

* ``paper``: Table I exactly, plus the paper's other stated choices (alpha 0.25, the best of
  Table III; a few thousand supervised states; tens of epochs). Values the paper does not give
  (batch size, fine-tuning schedule, pretraining steps, replay capacity) are marked
  "not in the paper" in the field help. Meant for a GPU.
* ``cpu_paper``: Table I's networks, learning rates, gamma and 5 x 3000-step test episodes and the
  paper's RL stage (eq. (8) rho, alpha 0.25, boundary samples, actor lr 1e-4), with 1500 critic +
  1500 actor steps per epoch (1/8 of Table I), 10 epochs and rewards x 0.1 in the TD target (see
  ``_CPU_PAPER``). Its supervised stage differs from the paper's because our feature network
  starts from scratch (no ImageNet weights can be fetched): 6000 bot frames instead of 3000,
  recorded while Ornstein-Uhlenbeck steering noise (std 1.8 deg, 1 s correlation) pushes the car
  off the racing line, so the dataset holds the off-line states a learning actor visits.
* ``cpu``: ``cpu_paper`` with an RL stage that holds the pretrained actor: L2 rho (Sec.
  III-D), alpha 100, no boundary samples, half of each actor batch from the supervised
  dataset, actor lr 1e-5 (see ``_CPU`` for why each; ``--preset cpu_paper`` is the faithful
  one), 10 epochs. Sized for the 2-core machine; the stage wall-clocks of a run are in its
  ``summary.json``.
* ``cpu_v1``: the default of ``python -m regq_agent.run``: ``cpu``'s method on the
  benchmark's env, ``RegQRacing-v1`` (wrong-way steps earn nothing), with 3 epochs instead of
  10 and, after the last test round, the fixed evaluation set (10 episodes from starts
  spread along the lap: the pretrained and the final actor beside the reference and the bot,
  ``evaluation.json``). See ``_CPU_V1`` for why 3 epochs.
* ``smoke``: a first look / CI run, under 3 minutes: small images, short episodes, tiny widths,
  on ``RegQRacing-v1``, with a 2-episode evaluation set.
* ``state``: the state track (``obs="state"``): ``cpu_v1``'s method, sizes and evaluation set
  on the env's state vector, with :data:`STATE_DEFAULTS` (the state track's own widths).
  ``--obs state`` on a pixel preset brings those widths too (where no width flag is given).
* ``state_smoke``: ``smoke`` on the state track.

``paper``, ``cpu_paper`` and ``cpu`` run ``RegQRacing-v0``, the paper's task and the env of
the results they made; ``--env-id RegQRacing-v1`` moves any of them to the benchmark's env.

>>> cfg = PRESETS[DEFAULT_PRESET]
>>> cfg.gamma, cfg.actor_hidden, cfg.alpha, cfg.env_id, cfg.epochs
(0.9, (2002, 2002), 100.0, 'RegQRacing-v1', 3)
"""

from __future__ import annotations

from regq_agent.racing.config import RacingConfig

__all__ = ["DEFAULT_PRESET", "PRESETS", "STATE_DEFAULTS"]


# Table I exactly; the rest as stated in the paper or marked "not in the paper" in the help.
_PAPER = RacingConfig(
    preset="paper",
    env_id="RegQRacing-v0",
    device="auto",
    dataset_size=3000,
    dataset_steer_noise=0.0,
    finetune_epochs=10,
    finetune_optimizer="sgd",
    finetune_lr=1e-4,
    pretrain_steps=10_000,
    epochs=30,
    n_testing_episodes=5,
    l_testing_episodes=3000,
    n_gd_update_critic=12_500,
    n_gd_update_actor=12_500,
    actor_lr=1e-4,
    critic_lr=1e-5,
    supervised_lr=1e-4,
    supervised_momentum=0.9,
    soft_update=0.1,
    gamma=0.9,
    actor_hidden=(2002, 2002),
    critic_hidden=(2005, 2005),
    alpha=0.25,
    batch_size=64,
    replay_capacity=500_000,  # 31 test rounds x 15000 steps = 465k rows; 500k x 2017 B = 1.0 GB
)

# Table I's networks, learning rates, gamma and test episodes, 1/8 of its updates per epoch.
# With 1500 critic steps at lr 1e-5 the critic cannot grow to Q ~ r / (1 - gamma) ~ 340 within
# an epoch (Adam moves each weight by ~lr per step), so rewards are scaled by 0.1 in the TD
# target: Q ~ 34 is reachable, and the actor's objective (4) keeps its balance because both
# Q(x, pi) and the weight Q(x, ref) scale alike.
_CPU_PAPER = RacingConfig(preset="cpu_paper", env_id="RegQRacing-v0", reward_scale=0.1)

# The default: cpu_paper's scale with an RL stage that holds the pretrained actor. Five
# labelled deviations from the paper's RL stage (each one flag away; results/README.md has the
# ablation): rho is the squared L2 distance of Sec. III-D instead of eq. (8), whose
# 1 / (||ref||^2 + 1e-4) weighs near-straight states hundreds of times more than bends and
# pulls the steering towards 0; alpha 100 (with the L2 rho the regulariser is ~1/(||ref||^2 +
# eps) smaller than with eq. (8), so this is the paper's alpha ~0.1-1 range); no boundary
# samples (on noise-free on-policy data they make Q(x, a) a tent peaked at a = 0 whose gradient
# pulls every action straight); half of each actor batch from the supervised dataset (the
# bot's labels on the visited states are added to the pretraining set, not swapped for it); and
# actor lr 1e-5 instead of 1e-4 (Adam moves every weight by ~lr a step, which at 1e-4 undoes
# what the SGD pretraining learned within an epoch).
_CPU = _CPU_PAPER.replace(preset="cpu", alpha=100.0, rho_form="l2", boundary_weight=0.0,
                          actor_dataset_share=0.5, actor_lr=1e-5)

# The main job: cpu's method on the benchmark's env. 3 epochs, because the test rounds of
# cpu's 10-epoch run on the default track (results/racing_main_job_amd) are flat after epoch 1
# (82.3, 90.8, 89.2, 92.4, 89.0, ... % of the bot), and 3 epochs leave room in the job's
# wall-clock for the 10-episode evaluation set, which measures the actors on starts spread
# along the lap instead of the test rounds' start line.
_CPU_V1 = _CPU.replace(preset="cpu_v1", env_id="RegQRacing-v1", epochs=3, eval_episodes=10)

# A first look in a few minutes: small frames, short episodes, tiny networks.
_SMOKE = RacingConfig(
    preset="smoke",
    eval_episodes=2,
    image_size=48,
    feature_input_size=48,
    n_bot_episodes=1,
    dataset_size=200,
    dataset_episode_steps=200,
    finetune_epochs=1,
    finetune_batch_size=16,
    pretrain_steps=50,
    epochs=2,
    n_testing_episodes=1,
    l_testing_episodes=200,
    n_gd_update_critic=50,
    n_gd_update_actor=50,
    batch_size=32,
    replay_capacity=2000,
    actor_hidden=(64, 64),
    critic_hidden=(64, 64),
)

#: The state track's own defaults, applied wherever ``obs`` becomes ``"state"`` (the ``state``
#: presets, and ``--obs state`` on a pixel preset for the fields not typed): small MLPs, two
#: hidden layers of 256 for the actor and the critic (a common width for 9-17-d states in
#: TD3 and SAC; a first choice whose cost and worth are measured in results/, not assumed),
#: and no feature fine-tuning (there is no feature network). The current state alone is the
#: input (``state_history`` 1): a history is an option to be measured.
STATE_DEFAULTS: dict[str, object] = {"actor_hidden": (256, 256), "critic_hidden": (256, 256),
                                     "finetune_epochs": 0}

# The state track: the main job's method on the env's state vector, with the state track's
# budget: 14 epochs, so that the rounds the updates read hold 14 x 5 x 3000 = 210,000 samples
# (the first round count past 200k; a round is 5 episodes of the racing protocol), and
# learning-curve points on the fixed evaluation set once 25k, 50k, 100k and 200k samples are
# learned from (at 30k, 60k, 105k and 210k: the ends of rounds 2, 4, 7 and 14).
_STATE = _CPU_V1.replace(preset="state", obs="state", epochs=14,
                         curve_samples=(25_000, 50_000, 100_000, 200_000), **STATE_DEFAULTS)
# A first look at the state track: smoke's sizes (its 64 x 64 widths kept: it is a smoke).
_STATE_SMOKE = _SMOKE.replace(preset="state_smoke", obs="state", finetune_epochs=0)

#: Named presets.
PRESETS: dict[str, RacingConfig] = {"paper": _PAPER, "cpu": _CPU, "cpu_paper": _CPU_PAPER,
                                    "cpu_v1": _CPU_V1, "smoke": _SMOKE, "state": _STATE,
                                    "state_smoke": _STATE_SMOKE}
#: The preset of ``python -m regq_agent.run`` (the main job) and of ``racing --help``.
DEFAULT_PRESET = "cpu_v1"
