"""The fixed evaluation set of the racing benchmark: K episodes with starts spread along the lap.

Every actor of a racing comparison drives the same K episodes, so scores can be compared per
episode (paired) instead of as bare means. Episode ``k`` of ``K`` resets with seed
``seed + k`` and ``options={"start_progress": k / K}``: it starts, at rest, at fraction
``k / K`` of the lap, with the env's usual seeded jitter. Episode 0 is the default start.

>>> [(e.seed, e.options["start_progress"]) for e in evaluation_set(4, seed=100)]
[(100, 0.0), (101, 0.25), (102, 0.5), (103, 0.75)]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from regq_envs.numeric import is_integer

__all__ = ["EVALUATION_EPISODES", "EVALUATION_SEED", "EvalEpisode", "evaluation_set"]

#: Episodes in the default evaluation set.
EVALUATION_EPISODES = 10
#: First reset seed of the default evaluation set (apart from Algorithm 1's test-episode seeds).
EVALUATION_SEED = 10_000


@dataclass(frozen=True)
class EvalEpisode:
    """One episode of the evaluation set: its reset seed and reset options."""

    seed: int
    options: dict[str, Any] = field(default_factory=dict)


def evaluation_set(episodes: int = EVALUATION_EPISODES,
                   seed: int = EVALUATION_SEED) -> list[EvalEpisode]:
    """``episodes`` episodes whose starts are spread evenly along the lap (see the module)."""
    if not is_integer(episodes) or episodes < 1:
        raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
    if not is_integer(seed) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    episodes, seed = int(episodes), int(seed)  # NumPy ints too; the set holds Python ones
    return [EvalEpisode(seed + k, {"start_progress": k / episodes}) for k in range(episodes)]
