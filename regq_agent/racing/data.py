"""The racing task's data for Algorithm 1: the env of a run, the bot's episodes and dataset,
the lockstep test episodes, and the supervised dataset as the RL stage reads it."""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor
from tqdm import tqdm

import regq_agent.racing.diagnostics as diag
from regq_agent.networks import Actor, Critic
from regq_agent.peers import ibrl_select
from regq_agent.racing.config import ACTION_NAMES, RacingConfig
from regq_agent.racing.encoders import Encoder, ReferenceInState, feature_dtype, feature_stream
from regq_agent.racing.replay import FeatureReplayBuffer
from regq_agent.racing.results import EpisodeResult
from regq_agent.sac import GaussianActor
from regq_envs.atomic import atomic_write
from regq_envs.noise import ou_noise
from regq_envs.rollout import reference_policy, run_episode, run_lockstep


def make_env(cfg: RacingConfig, steps: int | None = None, track: str | None = None,
             **env_kwargs: Any) -> gym.Env:
    """The racing env of a run: ``cfg.env_id`` with the run's control and reference actor.

    As in the paper the agent's action +-1 spans ``steer_range`` of the lock (the whole lock by
    default) and the bot is clipped to ``bot_steer_limit`` (a quarter): the boundary samples
    ``Q(x, +-1) = 0`` of the critic then lie outside the bot's range, never on its saturated
    steering. ``control`` and ``reference`` reach ``gym.make`` only when they are not the
    env's defaults (``steer``, ``bot``), so a default run builds the env it always built.
    """
    kwargs = run_env_kwargs(cfg)
    if track is not None:
        kwargs["track"] = track
    env = gym.make(cfg.env_id, **kwargs, max_episode_steps=steps or cfg.l_testing_episodes,
                   **env_kwargs)
    # residual_base "reference": the state carries the reference's action after it
    return ReferenceInState(env) if cfg.residual_base == "reference" else env


def episode_seed(cfg: RacingConfig, epoch: int, episode: int) -> int:
    """Seed of test episode ``episode`` of ``epoch`` (epoch -1 is the bot's baseline)."""
    return cfg.seed * 100_000 + (epoch + 1) * 100 + episode


def run_bot_episodes(cfg: RacingConfig, epoch: int = -1,
                     episodes: int | None = None) -> list[EpisodeResult]:
    """Table II: the bot drives the run's test-episode protocol (``n_bot_episodes`` episodes on
    the seeds of epoch -1 by default; ``epoch`` and ``episodes`` give another round's seeds).
    Rows carry epoch -1, the bot's mark."""
    env = make_env(cfg)
    results = []
    for k in tqdm(range(cfg.n_bot_episodes if episodes is None else episodes),
                  desc="bot baseline", unit="episode"):
        seed = episode_seed(cfg, epoch, k)
        ep = run_episode(env, reference_policy, seed)
        results.append(EpisodeResult(-1, k, seed, ep.total_reward, ep.steps, ep.recoveries,
                                     ep.laps))
    return results


#: ``(n, d)`` Ornstein-Uhlenbeck steering noise (:func:`regq_envs.noise.ou_noise`).
steering_noise = ou_noise


def action_noise(rng: np.random.Generator, n: int, d: int, steer_std: float, pedal_std: float,
                 corr_s: float) -> NDArray[np.float64]:
    """``(n, d)`` Ornstein-Uhlenbeck noise on an action ``[steer, pedal]``: column 0 of std
    ``steer_std``, column 1 (``d = 2``) of std ``pedal_std`` (zeros, and no draw from ``rng``,
    when ``pedal_std`` is 0), both of correlation time ``corr_s`` seconds. For ``d = 1`` it is
    ``steering_noise(rng, n, 1, steer_std, corr_s)``, draw for draw."""
    noise = np.zeros((n, d))
    noise[:, :1] = steering_noise(rng, n, 1, steer_std, corr_s)
    if d > 1 and pedal_std > 0:
        noise[:, 1:] = ou_noise(rng, n, d - 1, pedal_std, corr_s)
    return noise


def collect_dataset(cfg: RacingConfig) -> dict[str, NDArray[Any]]:
    """Drive with the bot (plus steering noise) and record frames and reference actions.

    The executed steering is the bot's plus noise, an Ornstein-Uhlenbeck process of stationary
    std ``dataset_steer_noise`` and correlation time ``dataset_noise_corr_s`` (0: white noise),
    so the car drifts off the racing line for a while and the dataset shows the bot's
    corrections from there, the states a learning actor visits (the idea of DART, Laskey et
    al. 2017); the label is always the bot's action in the recorded state. With ``control``
    ``steer_pedals`` the pedal gets noise of std ``dataset_pedal_noise`` (default none) beside
    the steering's (:func:`action_noise`).

    Returns:
        ``frames`` (N, H, W, 3) uint8 (on the state track the state vectors, (N, S)
        float32), ``labels (N, d) float32 (the bot's action in each
        frame), ``actions`` (N, d) float32 (the executed action: label + noise, clipped),
        ``rewards`` (N,) float32 (the reward of that step), ``is_first`` (N,) bool.
    """
    if cfg.dataset_id:
        return dataset_from_minari(cfg)
    env = make_env(cfg, steps=cfg.dataset_episode_steps)
    rng = np.random.default_rng(cfg.seed + 7)
    n = cfg.dataset_size
    frames = np.empty((n, *env.observation_space.shape), dtype=env.observation_space.dtype)
    labels = np.empty((n, *env.action_space.shape), dtype=np.float32)
    actions = np.empty_like(labels)
    rewards = np.empty(n, dtype=np.float32)
    is_first = np.zeros(n, dtype=bool)
    noise = action_noise(rng, n, labels.shape[1], cfg.dataset_steer_noise,
                         cfg.dataset_pedal_noise, cfg.dataset_noise_corr_s)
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


def run_env_kwargs(cfg: RacingConfig) -> dict[str, Any]:
    """The ``gym.make(cfg.env_id, ...)`` keyword arguments of a run's env (episode length
    aside); ``control``, ``reference`` and ``obs_type`` only where they are not the env's
    defaults."""
    kwargs: dict[str, Any] = {"track": cfg.track, "obs_size": cfg.image_size,
                              "steer_range": cfg.steer_range,
                              "bot_steer_limit": cfg.bot_steer_limit}
    if cfg.control != "steer":
        kwargs["control"] = cfg.control
    if cfg.reference != "bot":
        kwargs["reference"] = cfg.reference
    if cfg.obs != "pixels":
        kwargs["obs_type"] = cfg.obs
    return kwargs


#: The env arguments a Minari dataset must share with the run that reads it, and the env's
#: defaults of those a run passes only when they differ (``control``, ``reference``).
DATASET_ENV_KEYS = ("track", "obs_size", "steer_range", "bot_steer_limit", "control",
                    "reference")
_ENV_DEFAULTS = {"control": "steer", "reference": "bot"}


def dataset_from_minari(cfg: RacingConfig) -> dict[str, NDArray[Any]]:
    """:func:`collect_dataset`'s arrays from the Minari dataset ``cfg.dataset_id``: every
    step of every episode (frames, the bot's labels from ``infos["reference_action"]``, the
    executed actions, rewards, episode starts). The dataset's env must be this run's env: the
    same id, control (so the same action width) and reference, track and sizes."""
    import inspect

    from regq_envs.dataset import DatasetError, load
    from regq_envs.racing.env import RegQRacing

    ds = load(cfg.dataset_id)
    spec = ds.spec.env_spec
    if spec is None or spec.id != cfg.env_id:
        raise DatasetError(f"dataset {cfg.dataset_id!r} was recorded on "
                           f"{spec.id if spec else None}, this run's env is {cfg.env_id}")
    defaults = {**_ENV_DEFAULTS, **{k: v.default for k, v in
                                    inspect.signature(RegQRacing).parameters.items()}}
    stored = {k: spec.kwargs.get(k, defaults.get(k)) for k in DATASET_ENV_KEYS}
    wanted = {**_ENV_DEFAULTS, **run_env_kwargs(cfg)}
    if stored["control"] != cfg.control:
        raise DatasetError(f"dataset {cfg.dataset_id!r} was recorded with control "
                           f"{stored['control']!r}, this run has --control {cfg.control}: "
                           f"its actions are {len(ACTION_NAMES.get(stored['control'], ()))}-d, "
                           f"the run's {cfg.action_dim}-d")
    if stored != wanted:
        want = {k: v for k, v in wanted.items() if stored[k] != v}
        raise DatasetError(f"dataset {cfg.dataset_id!r} was recorded on another env "
                           f"({ {k: stored[k] for k in want} }); record it with --env-kwargs "
                           f"'{json.dumps(want)}'")
    parts: dict[str, list[NDArray[Any]]] = {k: [] for k in ("frames", "labels", "actions",
                                                             "rewards", "is_first")}
    for ep in ds.iterate_episodes():
        n = len(ep.actions)
        parts["frames"].append(np.asarray(ep.observations[:n], dtype=np.uint8))
        parts["labels"].append(np.asarray(ep.infos["reference_action"][:n], dtype=np.float32))
        parts["actions"].append(np.asarray(ep.actions, dtype=np.float32).reshape(n, -1))
        parts["rewards"].append(np.asarray(ep.rewards, dtype=np.float32))
        parts["is_first"].append(np.arange(n) == 0)
    return {k: np.concatenate(v) for k, v in parts.items()}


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



@dataclass
class TestRound:
    """What one round of test (and exploration) episodes gave."""

    results: list[EpisodeResult]  #: the test episodes (the metrics)
    explore_steps: int  #: environment steps of the exploration episodes
    mean_abs_action: float  #: mean |action| the test episodes drove
    mean_abs_ref: float  #: the bot's mean |reference action| on the same states
    il_share: float = math.nan  #: ibrl: share of steps that drove the proposer's action
    #: d > 1: :func:`per_dimension_stats` of the test episodes (empty for steering alone)
    per_dimension: dict[str, float] = field(default_factory=dict)


def per_dimension_stats(actions: NDArray[np.float32], refs: NDArray[np.float32],
                        names: tuple[str, ...]) -> dict[str, float]:
    """Per action dimension ``j`` named ``names[j]``: ``mean_abs_action_<name>`` (mean
    ``|a_j|``), ``mean_abs_ref_<name>`` (mean ``|ref_j|``) and ``mean_abs_diff_<name>`` (mean
    ``|a_j - ref_j|``) over ``actions`` and ``refs`` ``(..., d)``, action units. Empty for
    ``d = 1`` (the scalar columns say it all)."""
    if len(names) < 2:
        return {}
    a, r = actions.reshape(-1, len(names)), refs.reshape(-1, len(names))
    out: dict[str, float] = {}
    for j, name in enumerate(names):
        out[f"mean_abs_action_{name}"] = float(np.abs(a[:, j]).mean())
        out[f"mean_abs_ref_{name}"] = float(np.abs(r[:, j]).mean())
        out[f"mean_abs_diff_{name}"] = float(np.abs(a[:, j] - r[:, j]).mean())
    return out


class ProposalChooser:
    """IBRL's acting rule (:func:`regq_agent.peers.ibrl_select`): the frozen ``proposer``'s
    action replaces the actor's where ``critic`` rates it higher. ``il_steps`` / ``steps``
    count how often it did."""

    def __init__(self, critic: Critic, proposer: Actor) -> None:
        self.critic, self.proposer = critic, proposer
        self.il_steps = self.steps = 0

    def __call__(self, feat: Tensor, prev_feat: Tensor, a_rl: Tensor,
                 prev_action: Tensor | None) -> Tensor:
        """Actions ``(N, d)``; ``prev_action`` ``None`` at an episode's first step (then each
        proposal is its own previous action, as in the replay)."""
        a_il = self.proposer(feat, prev_feat)
        q_rl = self.critic(feat, prev_feat, a_rl, a_rl if prev_action is None else prev_action)
        q_il = self.critic(feat, prev_feat, a_il, a_il if prev_action is None else prev_action)
        chosen, il_wins = ibrl_select(q_rl, q_il, a_rl, a_il)
        self.il_steps += int(il_wins.sum())
        self.steps += il_wins.numel()
        return chosen


class LockstepActor:
    """The siamese actor as a batch policy over N lockstep envs, recording what it sees.

    ``net`` is the run's encoder (:mod:`regq_agent.racing.encoders`), driven as a feature
    stream. After the episodes: ``feats`` ``(steps + 1, N, F)`` (every step's features, in
    the encoder's storage dtype: float16 for frames, float32 for states),
    ``actions`` and ``ref_actions`` ``(steps, N, d)``, ``rewards`` ``(steps, N)``. ``noise``
    ``(steps, N, d)`` is added to the actor's action (clipped to [-1, 1]) where non-zero;
    ``pre_noise`` (same shape, or ``None``) is added to the actor's own proposal before IBRL's
    choice (its exploration noise); for a :class:`~regq_agent.sac.GaussianActor` it is the
    standard normal noise of the policy's draws (``act``). With ``repeat`` k > 1 the actor
    decides at steps 0, k, 2k, ... and its action is held in between (the frames are still
    recorded every step).
    """

    def __init__(self, net: Encoder, actor: Actor, steps: int, noise: NDArray[np.float32],
                 chooser: ProposalChooser | None = None, repeat: int = 1,
                 pre_noise: NDArray[np.float32] | None = None) -> None:
        self.net, self.actor, self.noise, self.chooser = net, actor, noise, chooser
        self.stream = feature_stream(net)
        self.repeat, self.pre_noise = repeat, pre_noise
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
            self._feat = self._prev = self.stream.begin(obs)
            self.feats = torch.empty((len(self.actions) + 1, *self._feat.shape),
                                     dtype=feature_dtype(self.net))
            self.feats[0] = self._feat.cpu()
        self.ref_actions[t] = np.stack([i["reference_action"] for i in infos])
        if t % self.repeat:  # between decisions the action is held
            self.actions[t] = self.actions[t - 1]
            return self.actions[t].copy()
        with torch.no_grad():
            if self.pre_noise is not None and isinstance(self.actor, GaussianActor):
                a_t = self.actor.act(self._feat, self._prev,  # sac: a draw from the policy
                                     torch.from_numpy(self.pre_noise[t]))
            else:
                a_t = self.actor(self._feat, self._prev)
                if self.pre_noise is not None:
                    a_t = (a_t + torch.from_numpy(self.pre_noise[t]).to(a_t.device)).clamp(-1, 1)
            if self.chooser is not None:
                prev_a = None if t == 0 else torch.from_numpy(self.actions[t - 1])
                a_t = self.chooser(self._feat, self._prev, a_t, prev_a)
            a = a_t.cpu().numpy()
        a = np.clip(a + self.noise[t], -1.0, 1.0) if self.noisy else a
        self.actions[t] = a
        return a

    def on_step(self, t: int, actions: NDArray[Any], obs: NDArray[np.uint8],
                rewards: NDArray[np.float32], _infos: list[dict[str, Any]]) -> None:
        """:func:`run_lockstep`'s hook: the new frames' features become the current ones."""
        self.rewards[t] = rewards
        self._prev, self._feat = self._feat, self.stream.advance(obs, actions)
        self.feats[t + 1] = self._feat.cpu()
        self.t = t + 1


#: Online updates (``online``): env steps per lockstep episode between two update bursts;
#: each burst first stores the chunk's transitions of every episode (its last state stored
#: again as the next chunk's first, so that every transition is stored once).
ONLINE_CHUNK_STEPS = 10


def run_test_episodes(
    cfg: RacingConfig, envs: list[gym.Env], net: Encoder, actor: Actor,
    buffer: FeatureReplayBuffer | None, epoch: int, chooser: ProposalChooser | None = None,
    online: Callable[[int], None] | None = None,
) -> TestRound:
    """The epoch's episodes in lockstep; each is stored in the buffer as it ends.

    The first ``n_testing_episodes`` envs drive the actor deterministically (the test
    episodes); the others (``explore_episodes``) add Ornstein-Uhlenbeck noise of std
    ``explore_steer_noise`` to its steering (not to a pedal) and only feed the replay. With
    ``chooser`` (method ``ibrl``) every action is the better-rated of the actor's and the
    proposer's. The actor decides every ``action_repeat`` steps; a recipe with exploration
    noise (IBRL's published one) adds Gaussian noise of its ``explore_std`` to the actor's
    proposal in every episode, the test episodes included (they are Algorithm 1's data
    collection); method ``sac`` draws every action from its policy instead.

    With ``online`` (``schedule`` "online", and method ``sac``) the transitions go into the
    buffer every :data:`ONLINE_CHUNK_STEPS` steps instead of at the episodes' end, and
    ``online(n)`` is called after each chunk with the ``n`` samples just stored: the updates
    run while the episodes go on, and the actor drives them as it learns.
    """
    n, steps = len(envs), cfg.l_testing_episodes
    n_test = cfg.n_testing_episodes
    seeds = [episode_seed(cfg, epoch, k) for k in range(n)]
    d = envs[0].action_space.shape[0]
    noise = np.zeros((steps, n, d), dtype=np.float32)
    if n > n_test:  # one noise stream per exploration episode, seeded by (seed, epoch)
        rng = np.random.default_rng([cfg.seed, epoch, 1])
        for k in range(n_test, n):
            noise[:, k] = action_noise(rng, steps, d, cfg.explore_steer_noise, 0.0,
                                       cfg.dataset_noise_corr_s)
    rec = cfg.recipe()
    std = 1.0 if rec.stochastic else rec.explore_std  # sac: the standard normals of its draws
    pre_noise = None
    if std > 0:  # one stream per (seed, epoch), apart from the exploration episodes'
        pre_noise = (np.random.default_rng([cfg.seed, epoch, 2]).standard_normal(
            (steps, n, d)) * std).astype(np.float32)
    driver = LockstepActor(net, actor, steps, noise, chooser, cfg.action_repeat, pre_noise)
    on_step = driver.on_step
    if online is not None:
        if buffer is None:
            raise ValueError("online updates need the replay buffer")
        on_step = _online_hook(driver, buffer, online, steps)
    actor.eval()
    records = run_lockstep(envs, driver, seeds, steps, on_step=on_step,
                           desc=f"epoch {epoch} test episodes")
    actor.train()
    results = []
    for k, rec in enumerate(records):
        if buffer is not None and online is None:
            buffer.add_episode(driver.feats[:, k], driver.actions[:, k],
                               driver.ref_actions[:, k], driver.rewards[:, k])
        if k < n_test:
            results.append(EpisodeResult(epoch, k, rec.seed, rec.total_reward, rec.steps,
                                         rec.recoveries, rec.laps))
    return TestRound(results, (n - n_test) * steps,
                     float(np.abs(driver.actions[:, :n_test]).mean()),
                     float(np.abs(driver.ref_actions[:, :n_test]).mean()),
                     chooser.il_steps / max(1, chooser.steps) if chooser else math.nan,
                     per_dimension_stats(driver.actions[:, :n_test], driver.ref_actions[:, :n_test],
                                         cfg.action_names))


def _online_hook(driver: LockstepActor, buffer: FeatureReplayBuffer,
                 online: Callable[[int], None], steps: int) -> Callable[..., None]:
    """``driver.on_step``, then every :data:`ONLINE_CHUNK_STEPS` steps (and at the last) the
    chunk's transitions of each episode into ``buffer`` and ``online(samples stored)``."""
    flushed = [0]

    def on_step(t: int, actions: NDArray[Any], obs: NDArray[Any], rewards: NDArray[np.float32],
                infos: list[dict[str, Any]]) -> None:
        driver.on_step(t, actions, obs, rewards, infos)
        lo, hi = flushed[0], t + 1
        if hi - lo < ONLINE_CHUNK_STEPS and hi < steps:
            return
        for k in range(driver.actions.shape[1]):
            buffer.add_episode(driver.feats[lo:hi + 1, k], driver.actions[lo:hi, k],
                               driver.ref_actions[lo:hi, k], driver.rewards[lo:hi, k])
        flushed[0] = hi
        online((hi - lo) * driver.actions.shape[1])

    return on_step


@dataclass(frozen=True)
class LabelledDataset:
    """The supervised dataset as the RL stage reads it: frozen features and the bot's labels.

    ``feat`` ``(N, F)`` (float16 for frames, float32 for states), ``prev`` ``(N,)`` index of
    each row's previous frame, ``labels`` ``(N, d)`` (the bot's action), ``actions``
    ``(N, d)`` (the executed action).
    """

    feat: Tensor
    prev: Tensor
    labels: Tensor
    actions: Tensor

    @classmethod
    def build(cls, feats: Tensor, data: dict[str, NDArray[Any]],
              dtype: torch.dtype = torch.float16) -> LabelledDataset:
        """From :func:`collect_dataset`'s output and the frames' frozen features, stored as
        ``dtype``."""
        return cls(feats.to(dtype).cpu(),
                   torch.from_numpy(previous_index(data["is_first"])),
                   torch.from_numpy(data["labels"]), torch.from_numpy(data["actions"]))

    def loss7(self, actor: Actor, eps: float) -> float:
        """Loss (7) of ``actor`` on every row (what pretraining minimised)."""
        return diag.dataset_loss(actor, self.feat, self.feat[self.prev], self.labels, eps)


def save_dataset(dataset: LabelledDataset, path: Path) -> None:
    """Write the dataset's features and labels to ``path`` (``torch.save``, atomically)."""
    atomic_write(path, lambda f: torch.save(asdict(dataset), f))


