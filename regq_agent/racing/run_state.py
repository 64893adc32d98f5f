"""What a racing run has done so far (:class:`RunState`), saved in every checkpoint."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from torch import Tensor

__all__ = ["STAGES", "RunState"]

#: The stages before the epochs, in order (``RunState.stage`` is one of them, or "epochs").
STAGES = ("start", "baseline", "dataset", "features", "pretrain")


@dataclass
class RunState:
    """What a run has done so far; saved in every checkpoint (as a plain dict)."""

    stage: str = "start"  #: the last finished stage of STAGES, or "epochs"
    epoch: int = 0  #: the next epoch to run
    bot: list[dict[str, Any]] = field(default_factory=list)  #: the bot's episodes (rows)
    tests: list[dict[str, Any]] = field(default_factory=list)  #: every test episode (rows)
    timings: dict[str, float] = field(default_factory=dict)  #: wall-clock per stage, s
    stage_info: dict[str, Any] = field(default_factory=dict)  #: losses of the stages
    log: list[dict[str, Any]] = field(default_factory=list)  #: one entry per finished epoch
    tested_epoch: int | None = None  #: the epoch whose test episodes are in the buffer
    rounds: dict[int, dict[str, Any]] = field(default_factory=dict)  #: TestRound stats
    diagnostics: list[dict[str, Any]] = field(default_factory=list)  #: diagnostics.csv rows
    q_curves: list[dict[str, Any]] = field(default_factory=list)  #: critic_q.csv rows
    probe_states: dict[str, Tensor] | None = None  #: the Q(x, a) plot's fixed states
    explore_samples: int = 0  #: env steps of the exploration episodes
    dataset_in_replay: int | None = None  #: dataset transitions put in the replay, if any
    best_epoch: int | None = None  #: rl_keep_best: the epoch whose tested actor is kept
    best_mean: float | None = None  #: rl_keep_best: that epoch's mean test reward
    #: the epoch in progress once its critic phase is done: its log entry so far
    partial_epoch: dict[str, Any] | None = None

    def done(self, stage: str) -> bool:
        """Whether ``stage`` (one of STAGES) has finished."""
        return self.stage == "epochs" or STAGES.index(self.stage) >= STAGES.index(stage)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (what a checkpoint can hold)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunState:
        """From :meth:`to_dict` (older checkpoints' missing fields get their defaults)."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})
