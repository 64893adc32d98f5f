"""regq_agent.stats, seeds as the unit: per-seed means, whole-seed bootstrap, its coverage on
simulated experiments whose episodes are correlated within a seed, as the benchmark's are."""

from __future__ import annotations

import numpy as np
import pytest

from regq_agent.stats import (
    MIN_SEEDS_FOR_IQM,
    detectable_difference,
    seed_bootstrap,
    seed_estimate,
    seed_interval,
    trimmed_iqm,
)

TRUE_MEAN = 3.0
ICC = 0.7  # the benchmark's intra-class correlation of a seed's episodes is 0.66-0.81


def correlated_experiments(experiments: int, seeds: int = 10, episodes: int = 10,
                           icc: float = ICC, seed: int = 0) -> np.ndarray:
    """``(experiments, seeds, episodes)`` scores: a seed effect of variance ``icc`` shared by
    the seed's episodes plus episode noise of variance ``1 - icc``, around TRUE_MEAN."""
    rng = np.random.default_rng(seed)
    per_seed = rng.normal(0.0, np.sqrt(icc), (experiments, seeds, 1))
    return TRUE_MEAN + per_seed + rng.normal(0.0, np.sqrt(1 - icc),
                                             (experiments, seeds, episodes))


def per_episode_interval(y: np.ndarray, reps: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """The tables' former interval, vectorised over experiments ``y`` ``(E, S, K)``: the IQM
    of all ``S * K`` scores, the seeds resampled independently within each episode (each
    episode a stratum, as ``interval_estimate`` of the ``(S, K)`` array does)."""
    rng = np.random.default_rng(seed)
    e, s, k = y.shape
    lo, hi = np.empty(e), np.empty(e)
    for start in range(0, e, 100):
        chunk = y[start:start + 100]
        idx = rng.integers(0, s, size=(reps, 1, s, k))
        boot = trimmed_iqm(np.take_along_axis(chunk[None], idx, axis=2).reshape(
            reps, len(chunk), s * k))
        lo[start:start + 100], hi[start:start + 100] = np.quantile(boot, [0.025, 0.975], axis=0)
    return lo, hi


def coverage(lo: np.ndarray, hi: np.ndarray) -> float:
    return float(np.mean((lo <= TRUE_MEAN) & (hi >= TRUE_MEAN)))


def test_at_10_seeds_the_seed_interval_covers_the_true_mean_and_the_episode_one_does_not():
    y = correlated_experiments(1000)
    lo, hi = seed_interval(y.mean(axis=2, keepdims=True), reps=1000, seed=1)
    new = coverage(lo, hi)
    old = coverage(*per_episode_interval(y, reps=300))
    # 1000 experiments: a coverage's standard error is under 1 point
    assert 0.90 <= new <= 0.97, new
    assert old < new - 0.15, (old, new)  # about 0.6: episodes counted as independent


def test_the_vectorised_estimate_is_the_one_seed_estimate_gives_each_experiment():
    y = correlated_experiments(3)
    lo, hi = seed_interval(y.mean(axis=2, keepdims=True), reps=500, seed=2)
    for j in range(3):
        est = seed_estimate(y[j], seed=2, reps=500)
        assert est.statistic == "iqm" and est.seeds == 10 and est.episodes == 10
        assert est.point == pytest.approx(trimmed_iqm(y[j].mean(axis=1)))
        assert (est.lo, est.hi) == pytest.approx((lo[j], hi[j]))
        assert est.t_lo is None  # 10 seeds: no t-interval beside the bootstrap


def test_whole_seed_resampling_agrees_with_rliables_stratified_bootstrap():
    pytest.importorskip("rliable")
    from regq_agent.stats import interval_estimate

    means = np.random.default_rng(3).normal(size=(12, 2))  # runs = seeds, tasks = 2 tracks
    ours = seed_interval(means, reps=4000, seed=0)
    theirs = interval_estimate(means, seed=0, reps=4000)
    # the same resampling, other draws: the ends agree to Monte Carlo error
    assert ours[0] == pytest.approx(theirs.iqm_lo, abs=0.08)
    assert ours[1] == pytest.approx(theirs.iqm_hi, abs=0.08)


def test_below_10_seeds_the_point_is_the_mean_with_a_t_interval_beside_it():
    scores = np.array([[1.0, 3.0], [4.0, 6.0], [10.0, 12.0]])  # seed means 2, 5, 11
    est = seed_estimate(scores, reps=200)
    assert est.statistic == "mean" and est.point == pytest.approx(6.0)
    assert est.per_seed == pytest.approx((2.0, 5.0, 11.0))
    assert est.seed_sd == pytest.approx(np.std([2.0, 5.0, 11.0], ddof=1))
    half = 4.302653 * est.seed_sd / np.sqrt(3)  # t_{0.975, 2}
    assert (est.t_lo, est.t_hi) == pytest.approx((6.0 - half, 6.0 + half), rel=1e-5)
    # 3 seeds: a resample of seed means cannot leave their range
    assert 2.0 <= est.lo < est.point < est.hi <= 11.0
    assert MIN_SEEDS_FOR_IQM == 10


def test_one_seed_has_no_interval_and_bad_input_is_named():
    est = seed_estimate(np.array([[1.0, 2.0, 3.0]]))
    assert est.point == pytest.approx(2.0)
    assert est.lo is est.hi is est.t_lo is est.seed_sd is est.detectable is None
    with pytest.raises(ValueError, match="gain must be"):
        seed_estimate(np.zeros(4), name="gain")
    with pytest.raises(ValueError, match="NaN"):
        seed_estimate(np.array([[1.0, np.nan]]))
    with pytest.raises(ValueError, match=">= 2 seeds"):
        detectable_difference(1.0, 1)


def test_the_detectable_difference_is_detected_80_times_in_100():
    rng = np.random.default_rng(4)
    seeds, sd = 5, 2.0
    delta = detectable_difference(sd, seeds)
    from scipy.stats import ttest_1samp

    diffs = rng.normal(delta, sd, size=(4000, seeds))
    power = np.mean(ttest_1samp(diffs, 0.0, axis=1).pvalue < 0.05)
    assert 0.76 < power < 0.84, power  # the approximation errs a little on the safe side


def test_a_constant_difference_gives_a_zero_width_interval_and_the_draws_are_seeded():
    est = seed_estimate(np.full((4, 10), 2.5), reps=100)
    assert est.lo == est.point == est.hi == 2.5 and est.seed_sd == 0.0
    m = np.random.default_rng(5).normal(size=(6, 1))
    assert np.array_equal(seed_bootstrap(m, 50, seed=9), seed_bootstrap(m, 50, seed=9))


def test_at_3_seeds_the_t_interval_covers_and_the_whole_seed_bootstrap_undercovers():
    # the benchmark's 3 seeds: a resample of 3 seed means has 10 distinct values, so the
    # bootstrap cannot reach the t-interval's width; that is why the tables print both
    y = correlated_experiments(1000, seeds=3, seed=6)
    ests = [seed_estimate(y[j], seed=j, reps=300) for j in range(len(y))]  # 95.1%, 72.0%
    t_cover = np.mean([e.t_lo <= TRUE_MEAN <= e.t_hi for e in ests])
    boot_cover = np.mean([e.lo <= TRUE_MEAN <= e.hi for e in ests])
    assert t_cover >= 0.9 and boot_cover < 0.85, (t_cover, boot_cover)
