"""The statistics of every racing table: seeds are the unit of every interval.

One seed's evaluation episodes all come from one trained actor, so they are correlated and are
not independent draws: every interval over seeds is taken over the seeds' own means
(:func:`seed_estimate`). Per seed, the score (or the paired per-episode difference) is
averaged over the evaluation set; over the seeds the point is the IQM with
:data:`MIN_SEEDS_FOR_IQM` or more seeds and the mean below that, and the 95% CI comes from a
bootstrap that resamples whole seeds (rliable's stratified bootstrap with runs = seeds and
tasks = tracks or references, percentile method; never episodes as tasks). Below
:data:`MIN_SEEDS_FOR_IQM` seeds the paired t-interval is given beside it, and every estimate
states the seeds' SD and the smallest difference that a paired t-test on that many seeds
detects with 80% power (:func:`detectable_difference`).

The rest of this module is rliable's machinery on an array (:func:`interval_estimate`), used
for one run's own interval over its episodes: scores laid out as in ``rliable`` (Agarwal et
al., "Deep Reinforcement Learning at the Edge of the Statistical Precipice", NeurIPS 2021), a
``(num_runs, num_tasks)`` array. The interquartile mean (IQM) is the mean of the middle 50% of
all ``num_runs * num_tasks`` scores; its 95% CI comes from rliable's stratified bootstrap,
which resamples the runs within each task, with a fixed seed so that a table regenerates
exactly. A run's ``(K,)`` episodes become the runs of one task (:func:`over_episodes`). That
interval is about that one trained actor on the evaluation set, not about the method: another
seed's actor differs by more than its width. A ``(seeds, episodes)`` array must not be given
to it as runs x tasks (episodes as strata): that treats a seed's correlated episodes as
independent and gives intervals too narrow; :func:`seed_estimate` is the estimate over seeds.

Scores are normalised per episode by the default bot's return on that same episode, the
yardstick (:func:`pct_of`), and comparisons are paired per episode (:func:`paired_gain`):
the actor's return minus the baseline's, in points of the yardstick.

>>> est = interval_estimate(np.array([[1.0, 2.0, 3.0, 4.0]]), reps=200)
>>> est.iqm, est.mean
(2.5, 2.5)

``rliable`` is the ``stats`` extra (``pip install "regq[stats]"``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BOOTSTRAP_REPS",
    "MIN_SEEDS_FOR_IQM",
    "Estimate",
    "SeedEstimate",
    "detectable_difference",
    "interval_estimate",
    "iqm",
    "over_episodes",
    "paired_gain",
    "pct_of",
    "scores_array",
    "seed_bootstrap",
    "seed_estimate",
    "seed_interval",
    "seed_point",
    "trimmed_iqm",
]

#: Bootstrap replications of a table's CIs.
BOOTSTRAP_REPS = 2000
#: Seeds from which the point over seeds is the IQM (below: the mean of the seeds' means).
MIN_SEEDS_FOR_IQM = 10


def _rliable() -> tuple[Any, Any]:
    try:
        from rliable import library, metrics
    except ImportError as exc:  # the stats extra
        raise ImportError("regq_agent.stats needs rliable: pip install 'regq[stats]'") from exc
    return library, metrics


def scores_array(scores: ArrayLike, name: str = "scores") -> NDArray[np.float64]:
    """``scores`` as a float64 ``(num_runs, num_tasks)`` array; anything else is refused.

    Raises:
        ValueError: naming ``name``, if it is not 2-d, is empty or holds NaN or infinity.
    """
    a = np.asarray(scores, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"{name} must be a (num_runs, num_tasks) array, got shape {a.shape}")
    if a.size == 0:
        raise ValueError(f"{name} is empty (shape {a.shape})")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} holds {np.count_nonzero(~np.isfinite(a))} NaN or infinite "
                         "values")
    return a


def iqm(scores: ArrayLike) -> float:
    """The interquartile mean of a ``(num_runs, num_tasks)`` array (rliable's
    ``aggregate_iqm``: the 25% trimmed mean of all its scores)."""
    _, metrics = _rliable()
    return float(metrics.aggregate_iqm(scores_array(scores)))


def over_episodes(scores: ArrayLike, name: str = "scores") -> NDArray[np.float64]:
    """One run's per-episode scores ``(T,)`` or ``(1, T)`` as ``(T, 1)``: the episodes become
    the runs of one task, so the bootstrap resamples episodes."""
    a = np.asarray(scores, dtype=np.float64)
    if a.ndim == 2 and a.shape[0] == 1:
        a = a[0]
    if a.ndim != 1:
        raise ValueError(f"{name} must be one run's per-episode scores, (T,) or (1, T), "
                         f"got shape {a.shape}")
    return scores_array(a[:, None], name)


@dataclass(frozen=True)
class Estimate:
    """An aggregate of a score array with its 95% stratified-bootstrap CIs."""

    iqm: float  #: interquartile mean
    iqm_lo: float  #: lower end of its CI
    iqm_hi: float  #: upper end of its CI
    mean: float  #: plain mean
    mean_lo: float
    mean_hi: float
    runs: int  #: num_runs of the array
    tasks: int  #: num_tasks of the array

    def to_dict(self) -> dict[str, float | int]:
        """The fields as a plain dict (for JSON)."""
        return asdict(self)


def interval_estimate(scores: ArrayLike, seed: int = 0, reps: int = BOOTSTRAP_REPS,
                      confidence: float = 0.95, name: str = "scores") -> Estimate:
    """IQM and mean of ``scores`` ``(num_runs, num_tasks)`` with stratified-bootstrap CIs.

    The bootstrap is rliable's ``StratifiedBootstrap`` (percentile method, runs resampled
    within each task). rliable 1.2 draws its resampling indices from NumPy's global random
    state whatever ``random_state`` it is given, so that state is seeded with ``seed`` for the
    call and restored after it: the same ``seed`` gives the same CI.

    Args:
        scores: ``(num_runs, num_tasks)``; for one run, :func:`over_episodes` of its scores.
        seed: the bootstrap's seed.
        reps: bootstrap replications.
        confidence: coverage of the intervals.
        name: what ``scores`` is, for the error messages.
    """
    a = scores_array(scores, name)
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 1:
        raise ValueError(f"reps must be an int >= 1, got {reps!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    library, metrics = _rliable()

    def aggregates(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    point = aggregates(a)
    if a.shape[0] == 1 or np.all(a == a[0]):
        # nothing varies within a stratum: every resample is the array itself
        lo = hi = point
    else:
        saved = np.random.get_state()
        np.random.seed(seed)
        try:
            bs = library.StratifiedBootstrap(a)
            ci = bs.conf_int(aggregates, reps=reps, size=confidence, method="percentile")
        finally:
            np.random.set_state(saved)
        lo, hi = ci[0], ci[1]
    return Estimate(float(point[0]), float(lo[0]), float(hi[0]), float(point[1]),
                    float(lo[1]), float(hi[1]), a.shape[0], a.shape[1])


def _yardstick(yardstick: ArrayLike, shape: tuple[int, ...]) -> NDArray[np.float64]:
    y = np.asarray(yardstick, dtype=np.float64)
    try:
        y = np.broadcast_to(y, shape)
    except ValueError:
        raise ValueError(f"yardstick of shape {y.shape} does not match scores of shape "
                         f"{shape}: give one return per episode, (num_tasks,), or "
                         "(num_runs, num_tasks)") from None
    if not np.all(np.isfinite(y)) or np.any(y <= 0):
        raise ValueError("yardstick returns must be finite and > 0 (the default bot's return "
                         f"on each episode), got min {float(np.min(y)):g}")
    return y


def pct_of(returns: ArrayLike, yardstick: ArrayLike) -> NDArray[np.float64]:
    """``100 * returns / yardstick`` per episode: returns ``(num_runs, num_tasks)`` as % of the
    yardstick's return on the same episode, ``yardstick`` ``(num_tasks,)`` or
    ``(num_runs, num_tasks)``."""
    r = scores_array(returns, "returns")
    return 100.0 * r / _yardstick(yardstick, r.shape)


def paired_gain(actor: ArrayLike, baseline: ArrayLike,
                yardstick: ArrayLike) -> NDArray[np.float64]:
    """Per-episode paired differences ``100 * (actor - baseline) / yardstick``, in points of
    the yardstick's return on that episode.

    Args:
        actor: returns ``(num_runs, num_tasks)`` of the actor compared.
        baseline: returns of the baseline on the same runs' same episodes, the same shape.
        yardstick: the default bot's return on each episode, ``(num_tasks,)`` or the shape of
            ``actor``.
    """
    a = scores_array(actor, "actor returns")
    b = scores_array(baseline, "baseline returns")
    if a.shape != b.shape:
        raise ValueError(f"actor returns {a.shape} and baseline returns {b.shape} are not "
                         "paired: they must have the same (num_runs, num_tasks) shape")
    return 100.0 * (a - b) / _yardstick(yardstick, a.shape)


# ---------------------------------------------------------------------------------------------
# seeds as the unit: per-seed means, whole-seed bootstrap


def trimmed_iqm(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """The IQM over the last axis of ``x`` ``(..., n)``: the mean after cutting ``int(n / 4)``
    values from each end (scipy's ``trim_mean(x, 0.25)``, which rliable's ``aggregate_iqm``
    is), vectorised over the leading axes; returns ``(...)``."""
    n = x.shape[-1]
    cut = int(0.25 * n)
    return np.sort(x, axis=-1)[..., cut:n - cut].mean(axis=-1)


def _point(means: NDArray[np.float64]) -> NDArray[np.float64]:
    """The point over seeds of ``means`` ``(..., S, T)``: IQM of all ``S * T`` values with
    :data:`MIN_SEEDS_FOR_IQM` or more seeds, else their mean; returns ``(...)``."""
    flat = means.reshape(*means.shape[:-2], -1)
    return trimmed_iqm(flat) if means.shape[-2] >= MIN_SEEDS_FOR_IQM else flat.mean(axis=-1)


def seed_point(scores: ArrayLike) -> float:
    """The point over seeds of per-episode ``scores`` ``(S, K)``: each seed's mean over its
    episodes, then their IQM (:data:`MIN_SEEDS_FOR_IQM` seeds or more) or mean."""
    a = scores_array(scores)
    return float(_point(a.mean(axis=1)[:, None]))


def seed_bootstrap(means: ArrayLike, reps: int = BOOTSTRAP_REPS, seed: int = 0
                   ) -> NDArray[np.float64]:
    """Bootstrap replicates of the point over seeds (:func:`seed_estimate`'s), resampling
    whole seeds: within each task (column) the ``S`` seeds are drawn with replacement, as
    rliable's ``StratifiedBootstrap`` does with runs = seeds, tasks = columns.

    Args:
        means: per-seed means ``(..., S, T)``; leading axes are independent experiments
            (vectorised; each resampled with the same draws).
        reps: replications.
        seed: the draws' seed.

    Returns:
        ``(reps, ...)``: the point of each resample.
    """
    m = np.asarray(means, dtype=np.float64)
    s, t = m.shape[-2:]
    idx = np.random.default_rng(seed).integers(0, s, size=(reps, s, t))
    # m[..., idx[r, i, j], j] for every replicate r, drawn seed i and task j
    picked = np.take_along_axis(m[None, ...], idx.reshape((reps,) + (1,) * (m.ndim - 2)
                                                           + (s, t)), axis=-2)
    return _point(picked)


def seed_interval(means: ArrayLike, reps: int = BOOTSTRAP_REPS, seed: int = 0,
                  confidence: float = 0.95
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The percentile whole-seed bootstrap interval (:func:`seed_bootstrap`) of the point over
    seeds of ``means`` ``(..., S, T)``; returns ``(lo, hi)``, each ``(...)``. Where every seed
    has the same mean the interval is that value."""
    boot = seed_bootstrap(means, reps, seed)
    q = np.quantile(boot, [(1 - confidence) / 2, (1 + confidence) / 2], axis=0)
    return q[0], q[1]


def detectable_difference(sd: float, seeds: int, power: float = 0.8,
                          confidence: float = 0.95) -> float:
    """The smallest true mean difference that a two-sided paired t-test at level
    ``1 - confidence`` on ``seeds`` per-seed differences of SD ``sd`` detects with ``power``:
    ``(t_{1-a/2, n-1} + t_{power, n-1}) * sd / sqrt(n)`` (the usual approximation), in the
    units of ``sd``.

    Raises:
        ValueError: fewer than 2 seeds (no SD, nothing is detectable).
    """
    from scipy.stats import t as student

    if seeds < 2:
        raise ValueError(f"a detectable difference needs >= 2 seeds, got {seeds}")
    df = seeds - 1
    return float((student.ppf((1 + confidence) / 2, df) + student.ppf(power, df))
                 * sd / np.sqrt(seeds))


@dataclass(frozen=True)
class SeedEstimate:
    """An aggregate over seeds, each seed one value (its mean over the evaluation set).

    With one seed there is no interval: ``lo``, ``hi``, the t-interval, ``seed_sd`` and
    ``detectable`` are ``None``.
    """

    point: float  #: IQM of the seeds' means (>= MIN_SEEDS_FOR_IQM seeds), else their mean
    statistic: str  #: ``"iqm"`` or ``"mean"``: which the point is
    lo: float | None  #: lower end of the 95% whole-seed percentile bootstrap CI
    hi: float | None  #: upper end
    t_lo: float | None  #: the paired t-interval's lower end (below MIN_SEEDS_FOR_IQM seeds)
    t_hi: float | None
    seed_sd: float | None  #: SD (ddof 1) of the seeds' means
    detectable: float | None  #: smallest difference a paired t-test detects at 80% power
    seeds: int  #: seeds (runs)
    tasks: int  #: tasks (tracks or references), each seed resampled within it
    episodes: int  #: evaluation episodes averaged per seed and task
    per_seed: tuple[float, ...]  #: the seeds' means (first task's)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (for JSON), with ``over: "seeds"``."""
        return {**asdict(self), "per_seed": list(self.per_seed), "over": "seeds"}


def seed_estimate(scores: ArrayLike, seed: int = 0, reps: int = BOOTSTRAP_REPS,
                  confidence: float = 0.95, name: str = "scores") -> SeedEstimate:
    """The point over seeds of per-episode ``scores`` with its whole-seed bootstrap CI.

    Args:
        scores: ``(S, K)``: ``S`` seeds' scores (or paired differences) on the same ``K``
            evaluation episodes; or ``(S, T, K)`` for ``T`` tasks (tracks or references),
            each seed resampled within each task.
        seed: the bootstrap's seed.
        reps: bootstrap replications.
        confidence: coverage of the intervals.
        name: what ``scores`` is, for the error messages.

    Raises:
        ValueError: naming ``name``, if ``scores`` is not 2- or 3-d, is empty or not finite.
    """
    a = np.asarray(scores, dtype=np.float64)
    if a.ndim == 2:
        a = a[:, None, :]
    if a.ndim != 3:
        raise ValueError(f"{name} must be (seeds, episodes) or (seeds, tasks, episodes), got "
                         f"shape {np.shape(scores)}")
    if a.size == 0:
        raise ValueError(f"{name} is empty (shape {a.shape})")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} holds {np.count_nonzero(~np.isfinite(a))} NaN or infinite "
                         "values")
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 1:
        raise ValueError(f"reps must be an int >= 1, got {reps!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    means = a.mean(axis=2)  # (S, T): each seed's mean over its episodes
    s, t = means.shape
    point = float(_point(means))
    stat = "iqm" if s >= MIN_SEEDS_FOR_IQM else "mean"
    per_seed = tuple(float(x) for x in means[:, 0])
    if s < 2:
        return SeedEstimate(point, stat, None, None, None, None, None, None, s, t, a.shape[2],
                            per_seed)
    lo, hi = seed_interval(means, reps, seed, confidence)
    seed_means = means.mean(axis=1)  # over tasks: one value per seed
    sd = float(seed_means.std(ddof=1))
    t_lo = t_hi = None
    if s < MIN_SEEDS_FOR_IQM:
        from scipy.stats import t as student

        half = float(student.ppf((1 + confidence) / 2, s - 1)) * sd / np.sqrt(s)
        t_lo, t_hi = float(seed_means.mean() - half), float(seed_means.mean() + half)
    return SeedEstimate(point, stat, float(lo), float(hi), t_lo, t_hi, sd,
                        detectable_difference(sd, s, 0.8, confidence), s, t, a.shape[2],
                        per_seed)
