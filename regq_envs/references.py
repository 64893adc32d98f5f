"""Reference actors: the policies whose actions ``LabelWrapper`` puts in ``info``.

Two kinds live here:

* :class:`MLPReference` — a small trained actor (the shipped MuJoCo references were trained by
  plain DDPG, as in the paper's Sec. III-D), stored as a ``.npz`` file of weights plus a
  ``.json`` metadata sidecar, and evaluated with numpy (``regq_envs`` never imports torch).
* :class:`FetchReachReference` — an analytic proportional controller for gymnasium-robotics'
  ``FetchReach`` (move the gripper to the goal, gripper closed).

:func:`load_reference` turns a name (``"HalfCheetah-v5"``) or a path into either.

File format (``format = "regq-mlp-actor"``, ``format_version = 1``), arrays in the ``.npz``:

=====================  ============================  ==========================================
key                    shape / dtype                 meaning
=====================  ============================  ==========================================
``format``             str                           ``"regq-mlp-actor"``
``format_version``     int                           1
``activation``         str                           hidden activation, ``relu`` or ``tanh``
``n_layers``           int                           number of linear layers ``L``
``weight_{i}``         ``(in_i, out_i)`` float32     layer ``i`` weight (``x @ W + b``)
``bias_{i}``           ``(out_i,)`` float32          layer ``i`` bias
``layer_norm``         bool                          LayerNorm after each hidden linear layer
``ln_scale_{i}``       ``(out_i,)`` float32          LayerNorm gain (hidden layers only)
``ln_offset_{i}``      ``(out_i,)`` float32          LayerNorm bias (hidden layers only)
``layer_norm_eps``     float                         LayerNorm epsilon
``obs_dim``            int                           observation size
``obs_mean``           ``(obs_dim,)`` float32        observation normaliser mean
``obs_std``            ``(obs_dim,)`` float32        observation normaliser std (> 0)
``obs_clip``           float                         normalised observations clipped to +-this
``action_low``         ``(act_dim,)`` float32        action space lower bound
``action_high``        ``(act_dim,)`` float32        action space upper bound
=====================  ============================  ==========================================

Forward pass: ``z = clip((obs - mean) / std, -clip, clip)``; each hidden layer
``z = act(LN(z @ W + b))``; output ``u = tanh(z @ W + b)`` in ``[-1, 1]``; action
``low + (u + 1) / 2 * (high - low)``. The sidecar ``<stem>.json`` holds ``env_id``,
``trained_by`` (command, steps, seed) and ``evaluation`` (mean/std return over 10 episodes).

>>> ref = load_reference("FetchReach-v4")  # analytic; "HalfCheetah-v5" loads the shipped .npz
>>> obs = {"observation": np.zeros(10), "desired_goal": np.ones(3), "achieved_goal": np.zeros(3)}
>>> ref(obs).shape
(4,)
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from regq_envs.atomic import atomic_write, write_json
from regq_envs.numeric import is_finite_real

__all__ = [
    "ANALYTIC_REFERENCES",
    "FORMAT",
    "FORMAT_VERSION",
    "FetchReachReference",
    "MLPReference",
    "ReferenceActor",
    "ReferenceFileError",
    "load_reference",
    "reference_metadata",
    "references_dir",
    "shipped_references",
]

FORMAT = "regq-mlp-actor"
FORMAT_VERSION = 1
_ACTIVATIONS = ("relu", "tanh")


class ReferenceFileError(ValueError):
    """A reference actor file exists but cannot be used (corrupt, wrong format, bad shapes)."""


@runtime_checkable
class ReferenceActor(Protocol):
    """Anything ``LabelWrapper`` can call: ``obs -> action`` (one observation, env units)."""

    def __call__(self, obs: Any) -> np.ndarray:
        """Return the reference action for ``obs``, shape ``action_space.shape``."""
        ...


# --------------------------------------------------------------------------------------------
# Trained MLP actors (.npz + .json)
# --------------------------------------------------------------------------------------------


@dataclass(eq=False)
class MLPReference:
    """A trained deterministic MLP actor evaluated with numpy (see the module docstring).

    Call it with one observation ``(obs_dim,)`` or a batch ``(B, obs_dim)``; it returns
    float32 actions ``(act_dim,)`` / ``(B, act_dim)`` in the env's action units, inside
    ``[action_low, action_high]``.

    Attributes:
        weights, biases: per linear layer, ``(in, out)`` and ``(out,)``.
        ln_scales, ln_offsets: LayerNorm gain/bias per hidden layer (empty without LayerNorm).
        activation: hidden activation name.
        obs_mean, obs_std, obs_clip: observation normaliser.
        action_low, action_high: per-dimension action bounds.
        metadata: the sidecar JSON (empty if there is none).
        source: file it was loaded from (``""`` if built in memory).
    """

    weights: list[np.ndarray]
    biases: list[np.ndarray]
    obs_mean: np.ndarray
    obs_std: np.ndarray
    action_low: np.ndarray
    action_high: np.ndarray
    activation: str = "relu"
    ln_scales: list[np.ndarray] = field(default_factory=list)
    ln_offsets: list[np.ndarray] = field(default_factory=list)
    layer_norm_eps: float = 1e-5
    obs_clip: float = 5.0
    metadata: dict[str, Any] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        f32 = np.float32
        self.weights = [np.ascontiguousarray(w, dtype=f32) for w in self.weights]
        self.biases = [np.ascontiguousarray(b, dtype=f32) for b in self.biases]
        self.ln_scales = [np.asarray(s, dtype=f32) for s in self.ln_scales]
        self.ln_offsets = [np.asarray(o, dtype=f32) for o in self.ln_offsets]
        self.obs_mean = np.asarray(self.obs_mean, dtype=f32).reshape(-1)
        self.obs_std = np.asarray(self.obs_std, dtype=f32).reshape(-1)
        self.action_low = np.asarray(self.action_low, dtype=f32).reshape(-1)
        self.action_high = np.asarray(self.action_high, dtype=f32).reshape(-1)
        self._validate()
        self._half_range = (self.action_high - self.action_low) / 2
        self._mid = (self.action_high + self.action_low) / 2

    def _validate(self) -> None:
        where = f" in {self.source}" if self.source else ""

        def bad(msg: str) -> ReferenceFileError:
            return ReferenceFileError(f"invalid reference actor{where}: {msg}")

        if self.activation not in _ACTIVATIONS:
            raise bad(f"activation must be one of {_ACTIVATIONS}, got {self.activation!r}")
        if not self.weights or len(self.weights) != len(self.biases):
            raise bad(f"need >= 1 layer and one bias per weight, got {len(self.weights)} weights"
                      f" and {len(self.biases)} biases")
        n_hidden = len(self.weights) - 1
        if self.ln_scales and (len(self.ln_scales) != n_hidden or len(self.ln_offsets) != n_hidden):
            raise bad(f"LayerNorm needs {n_hidden} scales and offsets, got "
                      f"{len(self.ln_scales)} and {len(self.ln_offsets)}")
        width = self.obs_mean.shape[0]
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            if w.ndim != 2 or w.shape[0] != width or b.shape != (w.shape[1],):
                raise bad(f"layer {i}: weight {w.shape} / bias {b.shape} do not chain from "
                          f"width {width}")
            if self.ln_scales and i < n_hidden and (
                self.ln_scales[i].shape != b.shape or self.ln_offsets[i].shape != b.shape
            ):
                raise bad(f"layer {i}: LayerNorm parameters must have shape {b.shape}")
            width = w.shape[1]
        act_dim = self.action_low.shape[0]
        if width != act_dim or self.action_high.shape != (act_dim,):
            raise bad(f"output width {width} does not match action bounds of size {act_dim}")
        if self.obs_std.shape != self.obs_mean.shape or not np.all(self.obs_std > 0):
            raise bad("obs_std must match obs_mean's shape and be > 0")
        if not (np.all(np.isfinite(self.action_low)) and np.all(np.isfinite(self.action_high))
                and np.all(self.action_low < self.action_high)):
            raise bad("action bounds must be finite with low < high")
        arrays = [*self.weights, *self.biases, *self.ln_scales, *self.ln_offsets, self.obs_mean]
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise bad("parameters contain NaN or inf")
        if not self.obs_clip > 0:
            raise bad(f"obs_clip must be > 0, got {self.obs_clip}")

    @property
    def obs_dim(self) -> int:
        """Observation size the actor expects."""
        return int(self.obs_mean.shape[0])

    @property
    def action_dim(self) -> int:
        """Number of action dimensions."""
        return int(self.action_low.shape[0])

    @property
    def env_id(self) -> str | None:
        """Gymnasium id the actor was trained on (from the metadata), if recorded."""
        env_id = self.metadata.get("env_id")
        return str(env_id) if env_id is not None else None

    def normalised_action(self, obs: np.ndarray) -> np.ndarray:
        """The actor's tanh output in ``[-1, 1]``, shape ``(act_dim,)`` or ``(B, act_dim)``."""
        x = np.asarray(obs, dtype=np.float32)
        if x.ndim not in (1, 2) or x.shape[-1] != self.obs_dim:
            raise ValueError(f"observation must have shape ({self.obs_dim},) or "
                             f"(B, {self.obs_dim}), got {x.shape}")
        z = np.clip((x - self.obs_mean) / self.obs_std, -self.obs_clip, self.obs_clip)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            z = z @ w + b
            if i == last:
                break
            if self.ln_scales:
                mu = z.mean(axis=-1, keepdims=True)
                var = z.var(axis=-1, keepdims=True)
                z = (z - mu) / np.sqrt(var + self.layer_norm_eps) * self.ln_scales[i] \
                    + self.ln_offsets[i]
            z = np.maximum(z, 0) if self.activation == "relu" else np.tanh(z)
        return np.tanh(z).astype(np.float32, copy=False)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Reference action in env units, float32, inside the action bounds."""
        u = self.normalised_action(obs)
        return np.clip(self._mid + u * self._half_range, self.action_low, self.action_high)

    def save(self, path: str | os.PathLike[str], metadata: Mapping[str, Any] | None = None) -> Path:
        """Write ``<path>.npz`` and its ``.json`` sidecar (metadata, default ``self.metadata``).

        Returns:
            The ``.npz`` path written.
        """
        npz = Path(path).with_suffix(".npz")
        npz.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = {
            "format": np.array(FORMAT),
            "format_version": np.array(FORMAT_VERSION),
            "activation": np.array(self.activation),
            "n_layers": np.array(len(self.weights)),
            "layer_norm": np.array(bool(self.ln_scales)),
            "layer_norm_eps": np.array(self.layer_norm_eps),
            "obs_dim": np.array(self.obs_dim),
            "obs_mean": self.obs_mean,
            "obs_std": self.obs_std,
            "obs_clip": np.array(self.obs_clip),
            "action_low": self.action_low,
            "action_high": self.action_high,
        }
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            arrays[f"weight_{i}"] = w
            arrays[f"bias_{i}"] = b
        for i, (s, o) in enumerate(zip(self.ln_scales, self.ln_offsets, strict=True)):
            arrays[f"ln_scale_{i}"] = s
            arrays[f"ln_offset_{i}"] = o
        atomic_write(npz, lambda f: np.savez(f, **arrays))
        meta = dict(self.metadata if metadata is None else metadata)
        meta.setdefault("format", FORMAT)
        meta.setdefault("format_version", FORMAT_VERSION)
        write_json(npz.with_suffix(".json"), meta)
        return npz

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> MLPReference:
        """Load ``<path>.npz`` (and its ``.json`` sidecar if present).

        Raises:
            FileNotFoundError: the ``.npz`` file does not exist.
            ReferenceFileError: the file is corrupt or not a ``regq-mlp-actor`` file.
        """
        npz = Path(path)
        if npz.suffix != ".npz":
            npz = npz.with_name(npz.name + ".npz") if npz.suffix != ".json" else \
                npz.with_suffix(".npz")
        if not npz.is_file():
            raise FileNotFoundError(f"reference actor file not found: {npz}")
        try:
            with np.load(npz, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as e:
            raise ReferenceFileError(f"cannot read reference actor file {npz}: {e}") from e

        def get(key: str) -> np.ndarray:
            if key not in arrays:
                raise ReferenceFileError(f"reference actor file {npz} lacks the entry {key!r}")
            return arrays[key]

        if str(get("format")) != FORMAT:
            raise ReferenceFileError(f"{npz} is not a {FORMAT} file (format={get('format')!s})")
        if int(get("format_version")) > FORMAT_VERSION:
            raise ReferenceFileError(f"{npz} has format_version {int(get('format_version'))}; "
                                     f"this regq reads up to {FORMAT_VERSION}")
        n = int(get("n_layers"))
        layer_norm = bool(get("layer_norm"))
        metadata = _read_sidecar(npz.with_suffix(".json"))
        actor = cls(
            weights=[get(f"weight_{i}") for i in range(n)],
            biases=[get(f"bias_{i}") for i in range(n)],
            ln_scales=[get(f"ln_scale_{i}") for i in range(n - 1)] if layer_norm else [],
            ln_offsets=[get(f"ln_offset_{i}") for i in range(n - 1)] if layer_norm else [],
            layer_norm_eps=float(get("layer_norm_eps")),
            activation=str(get("activation")),
            obs_mean=get("obs_mean"),
            obs_std=get("obs_std"),
            obs_clip=float(get("obs_clip")),
            action_low=get("action_low"),
            action_high=get("action_high"),
            metadata=metadata,
            source=str(npz),
        )
        if int(get("obs_dim")) != actor.obs_dim:
            raise ReferenceFileError(f"{npz}: obs_dim {int(get('obs_dim'))} does not match "
                                     f"obs_mean of size {actor.obs_dim}")
        return actor


# --------------------------------------------------------------------------------------------
# Analytic controllers
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FetchReachReference:
    """Proportional controller for gymnasium-robotics ``FetchReach``: gripper to goal, closed.

    Fetch actions are ``(dx, dy, dz, gripper)`` in ``[-1, 1]``; the env moves the gripper's
    mocap target by ``0.05 m`` times ``(dx, dy, dz)`` per step. The controller commands
    ``clip(gain * (desired_goal - grip_pos) / 0.05, -1, 1)`` and ``gripper = -1`` (closed);
    ``grip_pos`` is ``observation[:3]``. ``gain < 1`` damps the overshoot that the mocap lag
    gives a one-step dead-beat command.

    Args:
        gain: proportional gain (fraction of the remaining error commanded per step).

    >>> ref = FetchReachReference()
    >>> obs = {"observation": np.zeros(10), "desired_goal": np.array([0.01, 0.0, -1.0]),
    ...        "achieved_goal": np.zeros(3)}
    >>> ref(obs).tolist()
    [0.10000000149011612, 0.0, -1.0, -1.0]
    """

    gain: float = 0.5
    step_m: float = 0.05

    def __post_init__(self) -> None:
        if not (is_finite_real(self.gain) and self.gain > 0):
            raise ValueError(f"gain must be a finite number > 0, got {self.gain}")

    def __call__(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """Action ``(4,)`` (or ``(B, 4)`` for batched observations), float32, in ``[-1, 1]``."""
        if not isinstance(obs, Mapping) or "observation" not in obs or "desired_goal" not in obs:
            raise ValueError("FetchReachReference needs a Dict observation with 'observation' "
                             "and 'desired_goal' (a gymnasium-robotics Fetch task)")
        grip = np.asarray(obs["observation"], dtype=np.float64)[..., :3]
        goal = np.asarray(obs["desired_goal"], dtype=np.float64)
        move = np.clip(self.gain * (goal - grip) / self.step_m, -1.0, 1.0)
        gripper = -np.ones((*move.shape[:-1], 1))
        return np.concatenate([move, gripper], axis=-1).astype(np.float32)


#: Names that :func:`load_reference` maps to an analytic controller (no file).
ANALYTIC_REFERENCES: dict[str, type[FetchReachReference]] = {
    "FetchReach-v4": FetchReachReference,
    "FetchReachDense-v4": FetchReachReference,
}


# --------------------------------------------------------------------------------------------
# Finding and loading
# --------------------------------------------------------------------------------------------


def references_dir() -> Path:
    """Folder of the shipped reference actors (``regq_assets/references``).

    Falls back to ``<repo>/assets/references`` when running from a source tree where the
    ``regq_assets`` package is not installed.
    """
    try:
        from importlib.resources import files

        return Path(str(files("regq_assets") / "references"))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parent.parent / "assets" / "references"


def shipped_references() -> list[str]:
    """Names :func:`load_reference` accepts without a path: shipped files plus analytic ones."""
    folder = references_dir()
    files = sorted(p.stem for p in folder.glob("*.npz")) if folder.is_dir() else []
    return files + sorted(ANALYTIC_REFERENCES)


def _resolve(name_or_path: str | os.PathLike[str]) -> Path | str:
    """A shipped/analytic name stays a ``str``; anything else becomes the file's ``Path``."""
    text = os.fspath(name_or_path)
    if text in ANALYTIC_REFERENCES:
        return text
    shipped = references_dir() / f"{text}.npz"
    if os.sep not in text and "/" not in text and shipped.is_file():
        return shipped
    path = Path(text)
    if path.suffix not in (".npz", ".json") and not path.is_file():
        path = path.with_name(path.name + ".npz")
    elif path.suffix == ".json":
        path = path.with_suffix(".npz")
    if not path.is_file():
        names = ", ".join(shipped_references())
        raise FileNotFoundError(
            f"no reference actor {text!r}: not a shipped reference ({names}) and no file {path}"
        )
    return path


def load_reference(name_or_path: str | os.PathLike[str]) -> MLPReference | FetchReachReference:
    """Load a reference actor by shipped name (``"HalfCheetah-v5"``) or from a ``.npz`` path.

    Args:
        name_or_path: a name from :func:`shipped_references` or a path to a ``regq-mlp-actor``
            file (the ``.npz`` suffix may be left out).

    Returns:
        A callable ``obs -> action``.

    Raises:
        FileNotFoundError: neither a shipped name nor an existing file (the message names both).
        ReferenceFileError: the file exists but is corrupt or of another format.
    """
    where = _resolve(name_or_path)
    if isinstance(where, str):
        return ANALYTIC_REFERENCES[where]()
    return MLPReference.load(where)


def reference_metadata(name_or_path: str | os.PathLike[str]) -> dict[str, Any]:
    """The JSON sidecar of a reference actor (``{}`` for analytic ones or files without one).

    Cheap: reads only the ``.json`` file, e.g. to draw the reference's mean return in a plot.
    """
    where = _resolve(name_or_path)
    if isinstance(where, str):
        return {"env_id": where, "kind": "analytic", "class": ANALYTIC_REFERENCES[where].__name__}
    return _read_sidecar(where.with_suffix(".json"))


def _read_sidecar(meta_path: Path) -> dict[str, Any]:
    """A reference file's JSON metadata (``{}`` when there is none)."""
    if not meta_path.is_file():
        return {}
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as e:
        raise ReferenceFileError(f"cannot read metadata file {meta_path}: {e}") from e
    if not isinstance(meta, dict):
        raise ReferenceFileError(f"metadata file {meta_path} must hold a JSON object")
    return meta
