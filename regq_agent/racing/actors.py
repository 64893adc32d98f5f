"""A run's actors, loaded from its checkpoints and driven on a set of episodes.

    actor = load_actor(Path("runs/x/checkpoint.pt"))     # the final actor, ready to drive
    records = drive_actor(actor, evaluation_set(10), steps=3000)
    bot = drive_reference(actor.cfg, evaluation_set(10), steps=3000)   # the default bot

:class:`RunActor` is a checkpoint's frozen feature net and siamese actor (with IBRL's proposer
rule where the run has one); :func:`drive_actor` and :func:`drive_reference` drive an actor or
the env's reference driver on :class:`~regq_envs.racing.evaluation.EvalEpisode` s, all in one
lockstep batch, on envs an :class:`EnvPool` builds once and reuses. The evaluation that pairs
them is :mod:`regq_agent.racing.evaluate`.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray

from regq_agent.checkpoint import CHECKPOINT, PRETRAINED, load_checkpoint
from regq_agent.cli import UsageError
from regq_agent.networks import Actor
from regq_agent.precision import set_precision
from regq_agent.racing.config import RacingConfig, from_dict, to_dict
from regq_agent.racing.data import LockstepActor, ProposalChooser, make_env
from regq_agent.racing.encoders import (
    Encoder,
    actor_for_state,
    feature_stream,
    make_actor,
    make_encoder,
)
from regq_agent.racing.updates import make_critic
from regq_envs.racing.evaluation import EvalEpisode
from regq_envs.rollout import EpisodeRecord, run_lockstep
from regq_envs.video import VideoWriter

__all__ = [
    "EnvPool",
    "RunActor",
    "SiameseActorPolicy",
    "actor_fingerprint",
    "drive_actor",
    "drive_reference",
    "load_actor",
    "load_policy",
    "pretrained_checkpoint",
    "reference_actions",
]


@dataclass(frozen=True)
class RunActor:
    """A trained actor of a run with its frozen feature net, ready to drive."""

    cfg: RacingConfig  #: the run's config
    net: Encoder  #: frozen features of a frame (or the state track's encoder)
    actor: Actor  #: the siamese actor
    chooser: ProposalChooser | None  #: method ``ibrl``: the proposer rule it acts through
    stage: str  #: the checkpoint's stage, ``"pretrain"`` or ``"epochs"``
    epoch: int  #: the test round the actor drives (0: the pretrained actor)
    source: Path  #: the checkpoint file


def load_actor(path: Path) -> RunActor:
    """The actor of a run's checkpoint file ``path``: the acting actor its last test round
    drove (the learner when it has none) and, for method ``ibrl``, its proposer rule.

    Raises:
        UsageError: the checkpoint has no trained actor yet (before actor pretraining).
    """
    ck = load_checkpoint(path)
    cfg = from_dict(ck["config"])
    state = ck["state"]
    if state["stage"] not in ("pretrain", "epochs"):
        raise UsageError(f"{path} has no trained actor yet (stage {state['stage']!r})")
    net = make_encoder(cfg)
    net.load_state_dict(ck["featnet"])
    net.freeze()
    acting = ck.get("acting_actor") or ck["actor"]
    d = cfg.action_dim
    actor = actor_for_state(cfg, acting)  # a residual run's actor is a ResidualActor
    actor.load_state_dict(acting)
    actor.eval()
    modules: list[torch.nn.Module] = [net, actor]
    chooser = None
    if ck.get("proposer") is not None:
        critic = make_critic(cfg, d)  # the run's own critic: one, or its recipe's ensemble
        critic.load_state_dict(ck["critic"])
        proposer = make_actor(cfg)
        proposer.load_state_dict(ck["proposer"])
        for m in (critic, proposer):
            m.eval().requires_grad_(False)
        modules += [critic, proposer]
        chooser = ProposalChooser(critic, proposer)
    for module in modules:
        set_precision(module, cfg.precision)  # evaluated as it was trained
    # epoch e's round drives the actor updated by epochs 0 .. e-1; the last round has none
    epoch = 0 if state["stage"] == "pretrain" else min(int(state["epoch"]), cfg.epochs)
    return RunActor(cfg, net, actor, chooser, state["stage"], epoch, Path(path))


def load_policy(run: Path, checkpoint: str = CHECKPOINT
                ) -> tuple[RacingConfig, Encoder, Actor, str]:
    """The frozen feature net and actor of a run's checkpoint file (default its latest), and
    its stage."""
    a = load_actor(Path(run) / checkpoint)
    return a.cfg, a.net, a.actor, a.stage


def pretrained_checkpoint(run: Path, cfg: RacingConfig) -> Path | None:
    """The checkpoint of ``run``'s pretrained actor, or ``None`` where none is kept.

    Looked for in the run folder (``pretrained.pt``, written right after actor pretraining)
    and then in the sweep's layout, ``<out>/seed<S>/pretrained/`` beside ``<out>/seed<S>/<run>``
    (the shared pretrained actor an ``--init-from`` trial started from), which must be of the
    run's seed.
    """
    run = Path(run)
    own = run / PRETRAINED
    if own.exists():
        return own
    shared = run.parent / "pretrained"
    if shared.resolve() == run.resolve():
        return None
    for name in (PRETRAINED, CHECKPOINT):
        path = shared / name
        if path.exists():
            ck = load_checkpoint(path)
            if ck["state"]["stage"] == "pretrain" and ck["config"].get("seed") == cfg.seed:
                return path
    return None


class SiameseActorPolicy:
    """A run's actor as a :mod:`regq_envs.rollout` policy: frozen features of the current and
    the previous frame (the current one again at an episode's start) -> the action ``(d,)``
    (steering, or [steer, pedal]). ``net`` is driven as a feature stream (the state track's
    history starts afresh at each ``reset``)."""

    def __init__(self, net: Encoder, actor: Actor) -> None:
        self.net, self.actor = net, actor
        self._stream = feature_stream(net)
        self._feat: torch.Tensor | None = None
        self._action: np.ndarray | None = None

    def reset(self, seed: int) -> None:
        self._feat = self._action = None

    def __call__(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        if self._feat is None or self._action is None:
            feat = self._stream.begin(obs[None])
        else:
            feat = self._stream.advance(obs[None], self._action[None])
        prev = feat if self._feat is None else self._feat
        self._feat = feat
        with torch.no_grad():
            self._action = self.actor(feat, prev)[0].numpy()
        return self._action


def _env_key(cfg: RacingConfig, steps: int, track: str | None) -> str:
    # the env does not depend on the run's seed: seeds of one config share their envs
    return repr((sorted((k, v) for k, v in to_dict(cfg).items() if k != "seed"), steps, track))


class EnvPool:
    """The evaluation's envs, built once per env config and reused by every actor that drives
    on it (``reset(seed=..., options=...)`` starts each episode afresh), and the default bot's
    records per env config and evaluation set, which runs of one config share."""

    def __init__(self) -> None:
        self._envs: dict[str, list[gym.Env]] = {}
        self._bot: dict[str, list[EpisodeRecord]] = {}

    def get(self, cfg: RacingConfig, n: int, steps: int, track: str | None) -> list[gym.Env]:
        """``n`` envs of the run's env (``make_env``) with ``steps``-step episodes."""
        envs = self._envs.setdefault(_env_key(cfg, steps, track), [])
        while len(envs) < n:
            envs.append(make_env(cfg, steps=steps, track=track))
        return envs[:n]

    def bot(self, cfg: RacingConfig, episodes: Sequence[EvalEpisode], steps: int,
            track: str | None) -> list[EpisodeRecord]:
        """The default bot's records on ``episodes`` (driven once per env config)."""
        key = repr((_env_key(_with_reference(cfg, "bot"), steps, track),
                    [(e.seed, sorted(e.options.items())) for e in episodes]))
        if key not in self._bot:
            self._bot[key] = drive_reference(cfg, episodes, steps, track, "bot", self)
        return self._bot[key]

    def reference(self, cfg: RacingConfig, episodes: Sequence[EvalEpisode], steps: int,
                  track: str | None) -> list[EpisodeRecord]:
        """The run's own reference (its config's ``reference``, else the default bot) on
        ``episodes``: the default bot's records where that is the reference."""
        reference = str(getattr(cfg, "reference", "bot"))
        if reference == "bot":
            return self.bot(cfg, episodes, steps, track)
        return drive_reference(cfg, episodes, steps, track, reference, self)

    def close(self) -> None:
        """Close every env."""
        for envs in self._envs.values():
            for env in envs:
                env.close()
        self._envs.clear()


def drive_actor(actor: RunActor, episodes: Sequence[EvalEpisode], steps: int,
                track: str | None = None, video: Path | None = None,
                pool: EnvPool | None = None) -> list[EpisodeRecord]:
    """``actor`` deterministically on ``episodes`` of ``steps`` steps, all in one lockstep
    batch, on the run's env (``track``: another track); ``video``: an MP4 of the first
    episode; ``pool``: where the envs come from (default: built for this call)."""
    cfg = actor.cfg
    own = pool is None
    pool = pool or EnvPool()
    envs = pool.get(cfg, len(episodes), steps, track)
    viewer = None
    if video is not None:  # the first episode on an env that also renders the 480 px view
        viewer = make_env(cfg, steps=steps, track=track, render_mode="rgb_array")
        envs = [viewer, *envs[1:]]
    d = envs[0].action_space.shape[0]
    driver = LockstepActor(actor.net, actor.actor, steps,
                           np.zeros((steps, len(envs), d), dtype=np.float32), actor.chooser)
    writer = None if viewer is None or video is None else VideoWriter(
        video, fps=viewer.metadata["render_fps"])

    def on_step(t: int, actions: NDArray[Any], obs: NDArray[np.uint8],
                rewards: NDArray[np.float32], infos: list[dict[str, Any]]) -> None:
        driver.on_step(t, actions, obs, rewards, infos)
        if writer is not None:
            writer.write(envs[0].render())

    try:
        return run_lockstep(envs, driver, [e.seed for e in episodes], steps, on_step=on_step,
                            desc=f"{actor.source.name} on the evaluation set",
                            options=[e.options for e in episodes])
    finally:
        if writer is not None:
            writer.close()
        if viewer is not None:
            viewer.close()
        if own:
            pool.close()


def reference_actions(_obs: NDArray[Any], infos: Sequence[dict[str, Any]]) -> NDArray[Any]:
    """A lockstep batch policy that drives each env's reference: ``info["reference_action"]``
    stacked, ``(N, d)``."""
    return np.stack([i["reference_action"] for i in infos])


def _with_reference(cfg: RacingConfig, reference: str) -> RacingConfig:
    # a config with a ``reference`` field names the env's reference driver through it
    return cfg.replace(reference=reference) if hasattr(cfg, "reference") else cfg


def drive_reference(cfg: RacingConfig, episodes: Sequence[EvalEpisode], steps: int,
                    track: str | None = None, reference: str = "bot",
                    pool: EnvPool | None = None) -> list[EpisodeRecord]:
    """The env's reference driver (``info["reference_action"]``) on ``episodes``, in lockstep,
    on the run's env with ``reference`` as its reference (``"bot"``: the default bot)."""
    if reference != "bot" and not hasattr(cfg, "reference"):
        raise UsageError(f"reference {reference!r}: this version's racing config has no "
                         "reference field")
    own = pool is None
    pool = pool or EnvPool()
    envs = pool.get(_with_reference(cfg, reference), len(episodes), steps, track)
    try:
        return run_lockstep(envs, reference_actions, [e.seed for e in episodes], steps,
                            desc=f"{reference} on the evaluation set",
                            options=[e.options for e in episodes])
    finally:
        if own:
            pool.close()


def actor_fingerprint(actor: RunActor) -> str:
    """SHA-256 (hex) of ``actor``'s feature net and actor weights and whether it acts through
    a proposer rule: two actors with one fingerprint drive alike on the same env and threads."""
    digest = hashlib.sha256(b"chooser" if actor.chooser is not None else b"actor")
    for part in (actor.net.state_dict(), actor.actor.state_dict()):
        for key in sorted(part):
            digest.update(key.encode())
            digest.update(part[key].detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()

