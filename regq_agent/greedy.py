"""Algorithm 1 of the paper on ``RegQRacing-v0``, top to bottom.

Stages, each checkpointed (atomically) into the run folder so that ``--resume`` continues after
the last finished one:

1. ``baseline``  the bot drives N_TESTING_EPISODES test episodes (Table II);
2. ``dataset``   the bot drives and its frames + reference actions are recorded;
3. ``features``  InceptionV1 (+ feature layer + control head) is fine-tuned on single frames with
                 loss (7), then frozen;
4. ``pretrain``  the siamese actor is pretrained on the dataset's features with loss (7), momentum
                 SGD and an exponential moving average of its parameters (soft update 0.1);
5. epochs        each epoch, greedily and in this order: N_TESTING_EPISODES deterministic test
                 episodes of L_TESTING_EPISODES steps feeding the replay buffer (epoch 0 measures
                 the pretrained actor alone), N_GD_UPDATE_CRITIC Adam steps on (6) with the
                 boundary samples, N_GD_UPDATE_ACTOR Adam steps on (3)-(5). A last round of test
                 episodes measures the final actor.

The N test episodes of an epoch run in lockstep, so the feature network sees a batch of N frames
per step (batched inference is several times faster on a CPU than N single frames).
"""

from __future__ import annotations

import copy
import csv
import itertools
import math
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor
from tqdm import tqdm

from regq_agent import diagnostics as diag
from regq_agent.buffer import FeatureBatch, FeatureReplayBuffer
from regq_agent.checkpoint import load_checkpoint, save_checkpoint
from regq_agent.cli import UsageError
from regq_agent.config import RacingConfig, from_dict, to_dict
from regq_agent.features import FeatureNet
from regq_agent.losses import (
    boundary_actions,
    boundary_loss,
    critic_td_loss,
    l2_distance,
    regularised_actor_loss,
    relative_l1,
    rho,
    supervised_loss,
    td_target,
)
from regq_agent.networks import Actor, Critic
from regq_envs.atomic import atomic_write, write_csv, write_json
from regq_envs.rollout import reference_policy, run_episode, run_lockstep

#: config fields read only by the RL stage's options (free to differ under --init-from)
RL_OPTIONS = ("rho_form", "weight_form", "boundary_weight", "critic_warmup_steps",
              "actor_dataset_share", "actor_lr_warmup_steps", "rl_soft_update",
              "explore_episodes", "explore_steer_noise", "critic_layer_norm")
STAGES = ("start", "baseline", "dataset", "features", "pretrain")
CHECKPOINT = "checkpoint.pt"
PRETRAINED = "pretrained.pt"  # the checkpoint as it was right after actor pretraining
DATASET = "dataset.npz"
DATASET_FEATURES = "dataset_features.pt"  # frozen features of the dataset, for the RL stage
DIAG_BATCH = 1024  # replay rows the per-epoch diagnostics are measured on


@dataclass(frozen=True)
class EpisodeResult:
    """One test episode's outcome (a row of ``metrics.csv``)."""

    epoch: int
    episode: int
    seed: int
    total_reward: float
    steps: int
    recoveries: int
    laps: int


# ----------------------------------------------------------------------------------------------
# environment glue
# ----------------------------------------------------------------------------------------------
def make_env(cfg: RacingConfig, steps: int | None = None, track: str | None = None,
             **env_kwargs: Any) -> gym.Env:
    """The racing env of a run: steering-only control, as in the paper.

    As in the paper the agent's action +-1 spans ``steer_range`` of the lock (the whole lock by
    default) and the bot is clipped to ``bot_steer_limit`` (a quarter): the boundary samples
    ``Q(x, +-1) = 0`` of the critic then lie outside the bot's range, never on its saturated
    steering.
    """
    return gym.make("RegQRacing-v0", track=track or cfg.track, obs_size=cfg.image_size,
                    steer_range=cfg.steer_range, bot_steer_limit=cfg.bot_steer_limit,
                    max_episode_steps=steps or cfg.l_testing_episodes, **env_kwargs)


def episode_seed(cfg: RacingConfig, epoch: int, episode: int) -> int:
    """Seed of test episode ``episode`` of ``epoch`` (epoch -1 is the bot's baseline)."""
    return cfg.seed * 100_000 + (epoch + 1) * 100 + episode


def run_bot_episodes(cfg: RacingConfig) -> list[EpisodeResult]:
    """Table II: the bot drives the run's test-episode protocol."""
    env = make_env(cfg)
    results = []
    for k in tqdm(range(cfg.n_bot_episodes), desc="bot baseline", unit="episode"):
        seed = episode_seed(cfg, -1, k)
        ep = run_episode(env, reference_policy, seed)
        results.append(EpisodeResult(-1, k, seed, ep.total_reward, ep.steps, ep.recoveries,
                                     ep.laps))
    return results


def steering_noise(rng: np.random.Generator, n: int, d: int, sigma: float, corr_s: float,
                   dt_s: float = 0.05) -> NDArray[np.float64]:
    """``(n, d)`` Ornstein-Uhlenbeck noise at ``dt_s`` steps: stationary std ``sigma``, lag-k
    autocorrelation ``exp(-k dt / corr_s)``; ``corr_s = 0`` gives white Gaussian noise."""
    decay = math.exp(-dt_s / corr_s) if corr_s > 0 else 0.0
    shocks = rng.normal(0.0, sigma, size=(n, d))
    out = np.empty((n, d))
    x = shocks[0]
    scale = math.sqrt(1.0 - decay * decay)
    for t in range(n):  # x <- decay x + sqrt(1 - decay^2) shock keeps the std at sigma
        out[t] = x = x if t == 0 else decay * x + scale * shocks[t]
    return out


def collect_dataset(cfg: RacingConfig) -> dict[str, NDArray[Any]]:
    """Drive with the bot (plus steering noise) and record frames and reference actions.

    The executed steering is the bot's plus noise, an Ornstein-Uhlenbeck process of stationary
    std ``dataset_steer_noise`` and correlation time ``dataset_noise_corr_s`` (0: white noise),
    so the car drifts off the racing line for a while and the dataset shows the bot's
    corrections from there, the states a learning actor visits (the idea of DART, Laskey et
    al. 2017); the label is always the bot's action in the recorded state.

    Returns:
        ``frames`` (N, H, W, 3) uint8, ``labels`` (N, d) float32 (the bot's action in each
        frame), ``actions`` (N, d) float32 (the executed action: label + noise, clipped),
        ``rewards`` (N,) float32 (the reward of that step), ``is_first`` (N,) bool.
    """
    env = make_env(cfg, steps=cfg.dataset_episode_steps)
    rng = np.random.default_rng(cfg.seed + 7)
    n = cfg.dataset_size
    frames = np.empty((n, *env.observation_space.shape), dtype=np.uint8)
    labels = np.empty((n, *env.action_space.shape), dtype=np.float32)
    actions = np.empty_like(labels)
    rewards = np.empty(n, dtype=np.float32)
    is_first = np.zeros(n, dtype=bool)
    noise = steering_noise(rng, n, labels.shape[1], cfg.dataset_steer_noise,
                           cfg.dataset_noise_corr_s)
    t = 0

    def noisy_bot(obs: NDArray[np.uint8], info: dict[str, Any]) -> NDArray[np.float32]:
        frames[t], labels[t] = obs, info["reference_action"]
        actions[t] = np.clip(labels[t] + noise[t], -1.0, 1.0)
        return actions[t]

    def record(_obs: Any, _action: Any, reward: float, _info: dict[str, Any]) -> None:
        nonlocal t
        rewards[t] = reward
        t += 1
        bar.update(1)

    bar = tqdm(total=n, desc="dataset", unit="step")
    seed = cfg.seed + 10_000
    while t < n:  # episodes of dataset_episode_steps; the next one's seed follows the step index
        is_first[t] = True
        run_episode(env, noisy_bot, seed, max_steps=n - t, on_step=record)
        seed = cfg.seed + 10_000 + t
    bar.close()
    return {"frames": frames, "labels": labels, "actions": actions, "rewards": rewards,
            "is_first": is_first}


def add_dataset_to_replay(buffer: FeatureReplayBuffer, feats: Tensor,
                          data: dict[str, NDArray[Any]]) -> int:
    """Store the dataset's episodes as replay transitions (``dataset_in_replay``).

    Each recorded episode of ``T`` frames gives ``T - 1`` transitions (the frame after its last
    action was never recorded). Returns the number of transitions added.

    Args:
        buffer: the run's replay buffer.
        feats: frozen features of ``data["frames"]``, ``(N, F)``.
        data: :func:`collect_dataset`'s output.
    """
    if "rewards" not in data or "actions" not in data:
        raise ValueError("dataset_in_replay needs the dataset's executed actions and rewards; "
                         f"this one has only {sorted(data)}")
    starts = [*np.flatnonzero(data["is_first"]).tolist(), len(data["is_first"])]
    added = 0
    for s, e in itertools.pairwise(starts):
        if e - s < 2:
            continue
        buffer.add_episode(feats[s:e], data["actions"][s:e - 1], data["labels"][s:e - 1],
                           data["rewards"][s:e - 1])
        added += e - s - 1
    return added


def previous_index(is_first: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Index of each step's previous frame: itself at an episode start, else the step before."""
    idx = np.arange(len(is_first))
    return np.where(is_first, idx, idx - 1)


# ----------------------------------------------------------------------------------------------
# stage 3: feature network fine-tuning on single frames
# ----------------------------------------------------------------------------------------------
def finetune_features(
    cfg: RacingConfig, net: FeatureNet, data: dict[str, NDArray[Any]], gen: torch.Generator
) -> dict[str, float]:
    """Fit ``net(frame) -> reference action`` with loss (7); 10% of frames held out."""
    device = net.head.weight.device
    frames, labels = data["frames"], torch.from_numpy(data["labels"]).to(device)
    n = len(frames)
    perm = torch.randperm(n, generator=gen).numpy()
    n_val = max(1, n // 10)
    val, train = perm[:n_val], perm[n_val:]
    if cfg.finetune_optimizer == "adam":
        opt: torch.optim.Optimizer = torch.optim.Adam(net.parameters(), lr=cfg.finetune_lr)
    else:
        opt = torch.optim.SGD(net.parameters(), lr=cfg.finetune_lr, momentum=0.9)

    def val_loss() -> float:
        net.eval()
        with torch.no_grad():
            preds = [net(frames[val[i:i + 64]]) for i in range(0, len(val), 64)]
        net.train()
        return float(supervised_loss(torch.cat(preds), labels[val]))

    first_val = val_loss()
    net.train()
    steps = cfg.finetune_epochs * max(1, len(train) // cfg.finetune_batch_size)
    bar = tqdm(range(steps), desc="feature fine-tune", unit="batch")
    for _ in bar:
        batch = train[torch.randint(len(train), (cfg.finetune_batch_size,), generator=gen).numpy()]
        loss = supervised_loss(net(frames[batch]), labels[batch], cfg.supervised_eps)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        bar.set_postfix(loss=f"{loss.item():.3f}")
    return {"val_loss_before": first_val, "val_loss_after": val_loss()}


def compute_features(net: FeatureNet, frames: NDArray[np.uint8], batch: int = 32) -> Tensor:
    """Frozen features of many frames, (N, F) float32."""
    chunks = [net.features(frames[i:i + batch]) for i in
              tqdm(range(0, len(frames), batch), desc="features", unit="batch", leave=False)]
    return torch.cat(chunks)


# ----------------------------------------------------------------------------------------------
# stage 4: supervised actor pretraining
# ----------------------------------------------------------------------------------------------
def pretrain_actor(
    cfg: RacingConfig, actor: Actor, feats: Tensor, data: dict[str, NDArray[Any]],
    gen: torch.Generator,
) -> dict[str, float]:
    """Loss (7) with momentum SGD; the actor ends as the moving average of its parameters."""
    labels = torch.from_numpy(data["labels"]).to(feats.device)
    prev = torch.from_numpy(previous_index(data["is_first"])).to(feats.device)
    opt = torch.optim.SGD(actor.parameters(), lr=cfg.supervised_lr,
                          momentum=cfg.supervised_momentum)
    ema = copy.deepcopy(actor)
    n = len(labels)
    losses = []
    bar = tqdm(range(cfg.pretrain_steps), desc="actor pretraining", unit="step")
    for _ in bar:
        idx = torch.randint(n, (cfg.batch_size,), generator=gen).to(feats.device)
        loss = supervised_loss(actor(feats[idx], feats[prev[idx]]), labels[idx],
                               cfg.supervised_eps)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        # ---- parameter smoothing (Sec. III-A): ema <- (1 - tau) ema + tau theta
        with torch.no_grad():
            for p_ema, p in zip(ema.parameters(), actor.parameters(), strict=True):
                p_ema.lerp_(p, cfg.soft_update)
        losses.append(loss.item())
        bar.set_postfix(loss=f"{loss.item():.3f}")
    actor.load_state_dict(ema.state_dict())
    with torch.no_grad():
        final = float(supervised_loss(actor(feats, feats[prev]), labels, cfg.supervised_eps))
    return {"loss_first": losses[0] if losses else math.nan, "loss_final_ema": final}


# ----------------------------------------------------------------------------------------------
# stage 5: greedy actor-critic epochs
# ----------------------------------------------------------------------------------------------
@dataclass
class TestRound:
    """What one round of test (and exploration) episodes gave."""

    results: list[EpisodeResult]  #: the test episodes (the metrics)
    explore_steps: int  #: environment steps of the exploration episodes
    mean_abs_action: float  #: mean |action| the test episodes drove
    mean_abs_ref: float  #: the bot's mean |reference action| on the same states


class LockstepActor:
    """The siamese actor as a batch policy over N lockstep envs, recording what it sees.

    After the episodes: ``feats`` ``(steps + 1, N, F)`` float16 (every frame's features),
    ``actions`` and ``ref_actions`` ``(steps, N, d)``, ``rewards`` ``(steps, N)``. ``noise``
    ``(steps, N, d)`` is added to the actor's action (clipped to [-1, 1]) where non-zero.
    """

    def __init__(self, net: FeatureNet, actor: Actor, steps: int, noise: NDArray[np.float32]
                 ) -> None:
        self.net, self.actor, self.noise = net, actor, noise
        n, d = noise.shape[1], noise.shape[2]
        self.noisy = bool(np.any(noise))
        self.actions = np.empty((steps, n, d), dtype=np.float32)
        self.ref_actions = np.empty((steps, n, d), dtype=np.float32)
        self.rewards = np.zeros((steps, n), dtype=np.float32)
        self.feats = torch.empty(0)
        self.t = 0
        self._feat = self._prev = torch.empty(0)

    def __call__(self, obs: NDArray[np.uint8], infos: list[dict[str, Any]]) -> NDArray[np.float32]:
        t = self.t
        if t == 0:  # the first frame: previous frame = current frame
            self._feat = self._prev = self.net.features(obs)
            self.feats = torch.empty((len(self.actions) + 1, *self._feat.shape),
                                     dtype=torch.float16)
            self.feats[0] = self._feat.cpu()
        with torch.no_grad():
            a = self.actor(self._feat, self._prev).cpu().numpy()
        a = np.clip(a + self.noise[t], -1.0, 1.0) if self.noisy else a
        self.actions[t] = a
        self.ref_actions[t] = np.stack([i["reference_action"] for i in infos])
        return a

    def on_step(self, t: int, _actions: NDArray[Any], obs: NDArray[np.uint8],
                rewards: NDArray[np.float32], _infos: list[dict[str, Any]]) -> None:
        """:func:`run_lockstep`'s hook: the new frames' features become the current ones."""
        self.rewards[t] = rewards
        self._prev, self._feat = self._feat, self.net.features(obs)
        self.feats[t + 1] = self._feat.cpu()
        self.t = t + 1


def run_test_episodes(
    cfg: RacingConfig, envs: list[gym.Env], net: FeatureNet, actor: Actor,
    buffer: FeatureReplayBuffer | None, epoch: int,
) -> TestRound:
    """The epoch's episodes in lockstep; each is stored in the buffer as it ends.

    The first ``n_testing_episodes`` envs drive the actor deterministically (the test
    episodes); the others (``explore_episodes``) add Ornstein-Uhlenbeck noise of std
    ``explore_steer_noise`` to its steering and only feed the replay.
    """
    n, steps = len(envs), cfg.l_testing_episodes
    n_test = cfg.n_testing_episodes
    seeds = [episode_seed(cfg, epoch, k) for k in range(n)]
    d = envs[0].action_space.shape[0]
    noise = np.zeros((steps, n, d), dtype=np.float32)
    if n > n_test:  # one noise stream per exploration episode, seeded by (seed, epoch)
        rng = np.random.default_rng([cfg.seed, epoch, 1])
        for k in range(n_test, n):
            noise[:, k] = steering_noise(rng, steps, d, cfg.explore_steer_noise,
                                         cfg.dataset_noise_corr_s)
    driver = LockstepActor(net, actor, steps, noise)
    actor.eval()
    records = run_lockstep(envs, driver, seeds, steps, on_step=driver.on_step,
                           desc=f"epoch {epoch} test episodes")
    actor.train()
    results = []
    for k, rec in enumerate(records):
        if buffer is not None:
            buffer.add_episode(driver.feats[:, k], driver.actions[:, k],
                               driver.ref_actions[:, k], driver.rewards[:, k])
        if k < n_test:
            results.append(EpisodeResult(epoch, k, rec.seed, rec.total_reward, rec.steps,
                                         rec.recoveries, rec.laps))
    return TestRound(results, (n - n_test) * steps,
                     float(np.abs(driver.actions[:, :n_test]).mean()),
                     float(np.abs(driver.ref_actions[:, :n_test]).mean()))


# ----------------------------------------------------------------------------------------------
# the regulariser of eq. (4) in the forms the config names
# ----------------------------------------------------------------------------------------------
def regulariser_distance(cfg: RacingConfig, pi: Tensor, ref: Tensor) -> Tensor:
    """rho of eq. (4), ``(B,)``: eq. (8) (``paper``), squared L2 (``l2``) or eq. (7)."""
    if cfg.rho_form == "l2":
        return l2_distance(pi, ref)
    if cfg.rho_form == "loss7":
        return relative_l1(pi, ref, cfg.supervised_eps)
    return rho(pi, ref, cfg.rho_eps)


def regulariser_weight(cfg: RacingConfig, q_ref: Tensor) -> Tensor:
    """w(x) of eq. (4), ``(B,)``, a constant: Q(x, ref), max(0, Q(x, ref)) or 1."""
    if cfg.weight_form == "constant":
        return torch.ones_like(q_ref)
    q_ref = q_ref.detach()
    return q_ref.clamp(min=0.0) if cfg.weight_form == "clamped" else q_ref


@dataclass(frozen=True)
class LabelledDataset:
    """The supervised dataset as the RL stage reads it: frozen features and the bot's labels.

    ``feat`` ``(N, F)`` float16, ``prev`` ``(N,)`` index of each row's previous frame,
    ``labels`` ``(N, d)`` (the bot's action), ``actions`` ``(N, d)`` (the executed action).
    """

    feat: Tensor
    prev: Tensor
    labels: Tensor
    actions: Tensor

    @classmethod
    def build(cls, feats: Tensor, data: dict[str, NDArray[Any]]) -> LabelledDataset:
        """From :func:`collect_dataset`'s output and the frames' frozen features."""
        return cls(feats.to(torch.float16).cpu(),
                   torch.from_numpy(previous_index(data["is_first"])),
                   torch.from_numpy(data["labels"]), torch.from_numpy(data["actions"]))

    def loss7(self, actor: Actor, eps: float) -> float:
        """Loss (7) of ``actor`` on every row (what pretraining minimised)."""
        return diag.dataset_loss(actor, self.feat, self.feat[self.prev], self.labels, eps)


def actor_batch(cfg: RacingConfig, buffer: FeatureReplayBuffer,
                dataset: LabelledDataset | None, gen: torch.Generator) -> FeatureBatch:
    """An actor batch: ``round(actor_dataset_share * batch_size)`` rows from the dataset (with
    the bot's labels as reference and the executed previous action), the rest from the replay.

    Only ``feat``, ``prev_feat``, ``prev_action`` and ``ref_action`` of dataset rows are real;
    their other fields are zeros (the actor loss reads none of them).
    """
    b = buffer.sample(cfg.batch_size, gen)
    n_data = round(cfg.actor_dataset_share * cfg.batch_size) if dataset is not None else 0
    if n_data == 0:
        return b
    idx = torch.randint(len(dataset.labels), (n_data,), generator=gen)
    prev = dataset.prev[idx]
    rows = {"feat": dataset.feat[idx].float(), "prev_feat": dataset.feat[prev].float(),
            "prev_action": dataset.actions[prev], "ref_action": dataset.labels[idx]}
    keep = cfg.batch_size - n_data
    return FeatureBatch(*(
        torch.cat([getattr(b, f)[:keep], rows[f].to(getattr(b, f).device)])
        if f in rows else torch.cat([getattr(b, f)[:keep],
                                     torch.zeros_like(getattr(b, f)[:n_data])])
        for f in FeatureBatch._fields))


def update_critic(
    cfg: RacingConfig, critic: Critic, actor: Actor, buffer: FeatureReplayBuffer,
    opt: torch.optim.Optimizer, gen: torch.Generator, steps: int | None = None,
) -> float:
    """``steps`` (N_GD_UPDATE_CRITIC) Adam steps on (6) plus ``boundary_weight`` times the
    boundary samples' Q(x, t1) = Q(x, t2) = 0; returns the mean loss. ``actor`` is the acting
    actor (it gives the TD target's next action)."""
    steps = cfg.n_gd_update_critic if steps is None else steps
    boundary = cfg.boundary_augmentation and cfg.boundary_weight > 0
    total = 0.0
    for _ in tqdm(range(steps), desc="critic updates", unit="step", leave=False):
        b = buffer.sample(cfg.batch_size, gen)
        # ---- TD target r + gamma Q(x', pi(x')), with the next state's previous action = c_i
        with torch.no_grad():
            next_action = actor(b.next_feat, b.next_prev_feat)
            q_next = critic(b.next_feat, b.next_prev_feat, next_action, b.next_prev_action)
            target = td_target(b.reward * cfg.reward_scale, q_next, cfg.gamma, b.terminated)
        if boundary:
            # ---- one forward pass for the real and the two boundary samples Q(x, t1), Q(x, t2)
            low, high = boundary_actions(b.action)
            q_all = critic(b.feat.repeat(3, 1), b.prev_feat.repeat(3, 1),
                           torch.cat([b.action, low, high]), b.prev_action.repeat(3, 1))
            q, q_low, q_high = q_all.chunk(3)
            loss = critic_td_loss(q, target) + cfg.boundary_weight * boundary_loss(q_low, q_high)
        else:
            q = critic(b.feat, b.prev_feat, b.action, b.prev_action)
            loss = critic_td_loss(q, target)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        total += loss.item()
    return total / max(1, steps)


def update_actor(
    cfg: RacingConfig, actor: Actor, critic: Critic, buffer: FeatureReplayBuffer,
    opt: torch.optim.Optimizer, gen: torch.Generator, dataset: LabelledDataset | None = None,
    acting: Actor | None = None, step0: int = 0,
) -> dict[str, float]:
    """N_GD_UPDATE_ACTOR Adam steps maximising (3): Q(x, pi) - alpha w(x) rho(pi, ref).

    Args:
        dataset: source of the ``actor_dataset_share`` rows of each batch.
        acting: the acting actor, moved towards ``actor`` by ``rl_soft_update`` after each step
            (``None`` or ``actor`` itself: no averaging).
        step0: actor steps taken before this call (for the lr warm-up).
    """
    critic.requires_grad_(False)
    need_q_ref = cfg.alpha > 0 and cfg.weight_form != "constant"
    q_sum = reg_sum = 0.0
    for k in tqdm(range(cfg.n_gd_update_actor), desc="actor updates", unit="step", leave=False):
        if cfg.actor_lr_warmup_steps:
            for group in opt.param_groups:
                group["lr"] = cfg.actor_lr * min(1.0, (step0 + k + 1) / cfg.actor_lr_warmup_steps)
        b = actor_batch(cfg, buffer, dataset, gen)
        pi = actor(b.feat, b.prev_feat)
        q_pi = critic(b.feat, b.prev_feat, pi, b.prev_action)
        with torch.no_grad():  # w(x), a constant
            q_ref = (critic(b.feat, b.prev_feat, b.ref_action, b.prev_action) if need_q_ref
                     else torch.zeros_like(q_pi))
        weight = regulariser_weight(cfg, q_ref)
        rho_value = regulariser_distance(cfg, pi, b.ref_action)
        loss = regularised_actor_loss(q_pi, weight, rho_value, cfg.alpha)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if acting is not None and acting is not actor:
            with torch.no_grad():  # ---- acting <- (1 - c) acting + c actor
                for p_act, p in zip(acting.parameters(), actor.parameters(), strict=True):
                    p_act.lerp_(p, cfg.rl_soft_update)
        q_sum += q_pi.mean().item()
        reg_sum += (weight * rho_value).mean().item()
    critic.requires_grad_(True)
    n = max(1, cfg.n_gd_update_actor)
    return {"actor_q": q_sum / n, "reg": reg_sum / n}


def measure_epoch(cfg: RacingConfig, epoch: int, actor: Actor, critic: Critic,
                  buffer: FeatureReplayBuffer, dataset: LabelledDataset,
                  round_: TestRound) -> dict[str, float]:
    """The ``diagnostics.csv`` row of ``epoch`` (see :mod:`regq_agent.diagnostics`)."""
    gen = torch.Generator().manual_seed(cfg.seed * 1000 + epoch)  # not the training stream
    row = diag.epoch_diagnostics(
        buffer.sample(DIAG_BATCH, gen), actor, critic, gamma=cfg.gamma,
        reward_scale=cfg.reward_scale, alpha=cfg.alpha,
        weight=lambda q: regulariser_weight(cfg, q),
        distance=lambda pi, ref: regulariser_distance(cfg, pi, ref),
        dataset_loss7=dataset.loss7(actor, cfg.supervised_eps))
    return {"epoch": epoch, **row, "mean_abs_action": round_.mean_abs_action,
            "mean_abs_ref": round_.mean_abs_ref}


# ----------------------------------------------------------------------------------------------
# results: metrics.csv, summary.json, the Fig. 3 plot
# ----------------------------------------------------------------------------------------------
def summarise(cfg: RacingConfig, bot: list[EpisodeResult], tests: list[EpisodeResult],
              timings: dict[str, float], stage_info: dict[str, Any] | None = None
              ) -> dict[str, Any]:
    """Table III columns from the test episodes, as percentages of the bot's (as the paper:
    ``max_R`` over the bot's best episode, ``max_mean_R`` over the bot's mean)."""
    bot_returns = np.array([r.total_reward for r in bot])
    by_epoch: dict[int, list[float]] = {}
    for r in tests:
        by_epoch.setdefault(r.epoch, []).append(r.total_reward)
    summary: dict[str, Any] = {
        "preset": cfg.preset, "alpha": cfg.alpha, "seed": cfg.seed, "track": cfg.track,
        "bot_mean_return": float(bot_returns.mean()) if len(bot) else None,
        "bot_max_return": float(bot_returns.max()) if len(bot) else None,
        "epochs_tested": len(by_epoch),
        "samples": sum(r.steps for r in tests),
        "explore_samples": int((stage_info or {}).get("explore_samples", 0)),
        "timings_s": {k: round(v, 1) for k, v in timings.items()},
        "stages": stage_info or {},
    }
    if by_epoch and len(bot):
        best = max(tests, key=lambda r: r.total_reward)
        means = {e: float(np.mean(v)) for e, v in by_epoch.items()}
        best_mean_epoch = max(means, key=lambda e: means[e])
        ref = summary["bot_mean_return"]
        summary.update({
            "max_R": best.total_reward, "epoch_max_R": best.epoch,
            # Table III: max_R against the bot's best episode, the best mean against its mean
            "pct_max_R": 100.0 * best.total_reward / summary["bot_max_return"],
            "max_mean_R": means[best_mean_epoch], "epoch_max_mean_R": best_mean_epoch,
            "pct_max_mean_R": 100.0 * means[best_mean_epoch] / ref,
            "pretrained_mean_R": means.get(0), "final_mean_R": means[max(means)],
            "pct_pretrained_mean_R": 100.0 * means[0] / ref if 0 in means else None,
            "pct_final_mean_R": 100.0 * means[max(means)] / ref,
        })
    return summary


def read_metrics(run: Path) -> tuple[list[EpisodeResult], list[EpisodeResult]]:
    """A run's ``metrics.csv`` as (bot episodes, test episodes)."""
    with (Path(run) / "metrics.csv").open() as f:
        rows = [EpisodeResult(int(r["epoch"]), int(r["episode"]), int(r["seed"]),
                              float(r["total_reward"]), int(r["steps"]), int(r["recoveries"]),
                              int(r["laps"])) for r in csv.DictReader(f)]
    return [r for r in rows if r.epoch < 0], [r for r in rows if r.epoch >= 0]


def write_results(out: Path, cfg: RacingConfig, bot: list[EpisodeResult],
                  tests: list[EpisodeResult], timings: dict[str, float],
                  stage_info: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write metrics.csv, summary.json and fig3.png (each replaced atomically)."""
    write_csv(out / "metrics.csv", [f.name for f in fields(EpisodeResult)],
              [asdict(r) for r in bot + tests])
    summary = summarise(cfg, bot, tests, timings, stage_info)
    write_json(out / "summary.json", summary)
    if tests:
        from regq_agent.plots import plot_epochs

        plot_epochs(out / "fig3.png", {f"alpha={cfg.alpha:g}": tests}, bot,
                    title=f"RegQRacing-v0 ({cfg.track}), preset {cfg.preset}, seed {cfg.seed}")
    return summary


# ----------------------------------------------------------------------------------------------
# the whole run
# ----------------------------------------------------------------------------------------------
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
    ckpt_path = out / CHECKPOINT
    if ckpt_path.exists() and not resume:
        raise FileExistsError(f"{out} already holds a run; pass --resume to continue it, or "
                              f"choose another --out")
    write_json(out / "config.json", to_dict(cfg))

    net = FeatureNet(1, input_size=cfg.feature_input_size,
                     feature_dim=cfg.feature_dim)
    device = resolve_device(cfg.device)
    net.to(device)
    actor = Actor(cfg.feature_dim, 1, cfg.actor_hidden).to(device)
    critic = Critic(cfg.feature_dim, 1, cfg.critic_hidden, cfg.critic_layer_norm).to(device)
    critic_opt = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr, fused=True)
    actor_opt = torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr, fused=True)
    buffer = FeatureReplayBuffer(cfg.replay_capacity, cfg.feature_dim, 1, device=device)
    gen = torch.Generator().manual_seed(cfg.seed)
    state: dict[str, Any] = {"stage": "start", "epoch": 0, "bot": [], "tests": [],
                             "timings": {}, "stage_info": {}}

    acting_state: dict[str, Tensor] | None = None
    source = ckpt_path if (resume and ckpt_path.exists()) else None
    if source is None and init_from is not None:
        source = Path(init_from) / PRETRAINED
        if not source.exists():
            source = Path(init_from) / CHECKPOINT
    if source is not None:
        ck = load_checkpoint(source)
        check_compatible(cfg, from_dict(ck["config"]), source,
                         same_run=source == ckpt_path)
        state = ck["state"]
        net.load_state_dict(ck["featnet"])
        if state["stage"] == "epochs" or STAGES.index(state["stage"]) >= STAGES.index("features"):
            net.freeze()
        actor.load_state_dict(ck["actor"])
        if source == ckpt_path:
            acting_state = ck.get("acting_actor")
            critic.load_state_dict(ck["critic"])
            critic_opt.load_state_dict(ck["critic_opt"])
            actor_opt.load_state_dict(ck["actor_opt"])
            buffer.load_state_dict(ck["buffer"])
            gen.set_state(ck["gen"])
        else:  # a fresh run from another run's pretrained actor
            if state["stage"] != "pretrain":
                raise ValueError(f"{source} is at stage {state['stage']!r}; --init-from needs a "
                                 "run that stopped right after pretraining")
            state = {**state, "epoch": 0, "tests": [], "tested_epoch": None, "log": []}
    # the acting actor drives the test episodes and gives the TD target; with rl_soft_update < 1
    # it is a moving average of the learner, otherwise the learner itself
    acting = actor if cfg.rl_soft_update >= 1 else copy.deepcopy(actor)
    if acting is not actor and acting_state is not None:
        acting.load_state_dict(acting_state)

    def checkpoint(stage: str) -> None:
        state["stage"] = stage
        save_checkpoint({
            "config": to_dict(cfg), "state": state, "featnet": net.state_dict(),
            "actor": actor.state_dict(), "critic": critic.state_dict(),
            "acting_actor": acting.state_dict() if acting is not actor else None,
            "critic_opt": critic_opt.state_dict(), "actor_opt": actor_opt.state_dict(),
            "buffer": buffer.state_dict(), "gen": gen.get_state(),
        }, ckpt_path)

    def publish() -> dict[str, Any]:
        info = {**state["stage_info"], "epoch_log": state.get("log", []),
                "explore_samples": state.get("explore_samples", 0)}
        summary = write_results(out, cfg, _rows(state["bot"]), _rows(state["tests"]),
                                state["timings"], info)
        if state.get("diagnostics"):
            write_csv(out / "diagnostics.csv", diag.DIAGNOSTIC_COLUMNS, state["diagnostics"])
        if state.get("q_curves"):
            write_csv(out / "critic_q.csv", ("epoch", *state["q_curves"][0]), state["q_curves"])
            diag.plot_q_curves(out / "critic_q.png", state["q_curves"],
                               title=f"Q(x, a) of four fixed states after each epoch's updates, "
                                     f"alpha {cfg.alpha:g}, seed {cfg.seed}")
        return summary

    def done(stage: str) -> bool:
        current = state["stage"]
        return current == "epochs" or STAGES.index(current) >= STAGES.index(stage)

    # ---- 1. the bot's baseline (Table II)
    if not done("baseline"):
        t0 = time.perf_counter()
        state["bot"] = [asdict(r) for r in run_bot_episodes(cfg)]
        state["timings"]["baseline"] = time.perf_counter() - t0
        checkpoint("baseline")

    # ---- 2. the supervised dataset
    data: dict[str, NDArray[Any]] | None = None
    dataset: LabelledDataset | None = None
    if not done("features"):
        dataset_file = out / DATASET
        if done("dataset") and dataset_file.exists():
            with np.load(dataset_file) as z:
                data = {k: z[k] for k in z.files}
        else:
            t0 = time.perf_counter()
            data = collect_dataset(cfg)
            atomic_write(dataset_file, lambda f: np.savez(f, **data))
            state["timings"]["dataset"] = time.perf_counter() - t0
            checkpoint("dataset")

    # ---- 3. feature fine-tuning, then the backbone is frozen
    if not done("features"):
        assert data is not None
        t0 = time.perf_counter()
        if cfg.backbone_weights:
            net.load_backbone_weights(cfg.backbone_weights)
        state["stage_info"]["features"] = finetune_features(cfg, net, data, gen)
        net.freeze()
        state["timings"]["features"] = time.perf_counter() - t0
        checkpoint("features")

    # ---- 4. supervised actor pretraining on frozen features
    if not done("pretrain"):
        if data is None:
            with np.load(out / DATASET) as z:
                data = {k: z[k] for k in z.files}
        t0 = time.perf_counter()
        feats = compute_features(net, data["frames"])
        dataset = LabelledDataset.build(feats, data)
        _save_dataset(dataset, out / DATASET_FEATURES)
        state["stage_info"]["pretrain"] = pretrain_actor(cfg, actor, feats, data, gen)
        state["timings"]["pretrain"] = time.perf_counter() - t0
        checkpoint("pretrain")
        # kept beside the rolling checkpoint, so other alphas can start from this actor later
        atomic_write(out / PRETRAINED, lambda f: f.write(ckpt_path.read_bytes()))
        if cfg.stop_after_pretrain:
            return publish()

    # ---- (optional, not in Algorithm 1) the dataset's transitions seed the replay buffer
    if cfg.dataset_in_replay and not state.get("dataset_in_replay"):
        t0 = time.perf_counter()
        # collected again (deterministic, seconds): the dataset file may belong to another
        # run folder (--init-from) or predate the recorded actions and rewards
        data = collect_dataset(cfg)
        added = add_dataset_to_replay(buffer, compute_features(net, data["frames"]), data)
        state["dataset_in_replay"] = added
        state["timings"]["dataset_in_replay"] = time.perf_counter() - t0
        checkpoint(state["stage"])

    # ---- the dataset's frozen features: the RL stage's forgetting measure and batch share
    if dataset is None:
        dataset = _dataset_features(cfg, net, out, init_from)

    # ---- 5. greedy epochs: test episodes -> critic updates -> actor updates
    envs = [make_env(cfg) for _ in range(cfg.n_testing_episodes + cfg.explore_episodes)]
    log = state.setdefault("log", [])
    rounds = state.setdefault("rounds", {})
    for epoch in range(state["epoch"], cfg.epochs + 1):
        t0 = time.perf_counter()
        if state.get("tested_epoch") != epoch:
            round_ = run_test_episodes(cfg, envs, net, acting, buffer, epoch)
            state["tests"].extend(asdict(r) for r in round_.results)
            rounds[epoch] = {k: v for k, v in asdict(round_).items() if k != "results"}
            if "probe_states" not in state:  # fixed states for the Q(x, a) plot
                probe_gen = torch.Generator().manual_seed(cfg.seed)
                state["probe_states"] = diag.pick_probe_states(buffer.sample(DIAG_BATCH,
                                                                             probe_gen))
            state["tested_epoch"] = epoch
            state["timings"]["epochs"] = state["timings"].get("epochs", 0.0) + (
                time.perf_counter() - t0)
            checkpoint("epochs")  # the episodes are in the buffer: a kill now loses nothing
            publish()
        round_ = TestRound([r for r in _rows(state["tests"]) if r.epoch == epoch],
                           **rounds.get(epoch, {"explore_steps": 0, "mean_abs_action": math.nan,
                                                "mean_abs_ref": math.nan}))
        t_test = time.perf_counter() - t0
        t0 = time.perf_counter()
        entry: dict[str, Any] = {"epoch": epoch, "test_s": t_test, "mean_reward": float(
            np.mean([r.total_reward for r in round_.results]))}
        if epoch < cfg.epochs:  # the last round only measures the final actor
            t1 = time.perf_counter()
            warmup = cfg.critic_warmup_steps if epoch == 0 else 0
            entry["critic_loss"] = update_critic(cfg, critic, acting, buffer, critic_opt, gen,
                                                 cfg.n_gd_update_critic + warmup)
            t2 = time.perf_counter()
            entry.update(update_actor(cfg, actor, critic, buffer, actor_opt, gen, dataset,
                                      acting, epoch * cfg.n_gd_update_actor))
            entry.update(critic_s=t2 - t1, actor_s=time.perf_counter() - t2)
        log.append(entry)
        row = measure_epoch(cfg, epoch, acting, critic, buffer, dataset, round_)
        row.update({k: entry[k] for k in diag.TRAINING_COLUMNS if k in entry})
        state.setdefault("diagnostics", []).append(row)
        curves = state.setdefault("q_curves", [])
        curves += [{"epoch": epoch, **r} for r in
                   diag.q_curves(critic, acting, state["probe_states"])]
        if cfg.tensorboard:
            _log_tensorboard(out, epoch, row, entry["mean_reward"])
        state["timings"]["epochs"] = state["timings"].get("epochs", 0.0) + (
            time.perf_counter() - t0)
        state["explore_samples"] = sum(r["explore_steps"] for r in rounds.values())
        state["epoch"] = epoch + 1
        checkpoint("epochs")
        summary = publish()
        tqdm.write(f"epoch {epoch}: mean test reward {entry['mean_reward']:.0f} "
                   f"({100 * entry['mean_reward'] / summary['bot_mean_return']:.1f}% of the bot)")
    return publish()


def _save_dataset(dataset: LabelledDataset, path: Path) -> None:
    atomic_write(path, lambda f: torch.save(asdict(dataset), f))


def _dataset_features(cfg: RacingConfig, net: FeatureNet, out: Path,
                      init_from: Path | None) -> LabelledDataset:
    """The supervised dataset's frozen features: from this run's or ``init_from``'s cache file,
    else recorded again (deterministic) and passed through the frozen network."""
    for folder in (out, init_from):
        if folder is not None and (Path(folder) / DATASET_FEATURES).exists():
            return LabelledDataset(**torch.load(Path(folder) / DATASET_FEATURES))
    data = collect_dataset(cfg)
    dataset = LabelledDataset.build(compute_features(net, data["frames"]), data)
    _save_dataset(dataset, out / DATASET_FEATURES)
    return dataset


def _log_tensorboard(out: Path, epoch: int, row: dict[str, Any], mean_reward: float) -> None:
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


def resolve_device(name: str) -> torch.device:
    """``"auto"``: CUDA when available, else the CPU; otherwise the named torch device."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def _rows(rows: list[dict[str, Any]]) -> list[EpisodeResult]:
    return [EpisodeResult(**r) for r in rows]


def check_compatible(cfg: RacingConfig, other: RacingConfig, source: Path, same_run: bool) -> None:
    """Refuse to resume (or initialise) from a checkpoint made with another configuration."""
    mine, theirs = to_dict(cfg), to_dict(other)
    free = {"epochs", "stop_after_pretrain", "torch_threads", "tensorboard"}
    if not same_run:  # --init-from: fields read only by the epochs (stage 5) may differ
        free |= {"preset", "alpha", "rho_eps", "boundary_augmentation", "n_gd_update_critic",
                 "n_gd_update_actor", "actor_lr", "critic_lr", "gamma", "reward_scale",
                 "replay_capacity", "critic_hidden", "n_testing_episodes",
                 "dataset_in_replay", *RL_OPTIONS}
    diff = sorted(k for k in mine if k not in free and mine[k] != theirs.get(k))
    if diff:
        raise UsageError(f"checkpoint {source} was made with another configuration "
                         f"(differs in {', '.join(diff)})")
