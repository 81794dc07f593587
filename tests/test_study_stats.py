"""The study's statistics against oracles: scipy's t-interval, coverage on synthetic studies,
negative controls, and the verdict logic."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from twmr_mj.study import stats


def synthetic(rng: np.random.Generator, k: int = 17, s: int = 5, true_diff: float = 0.0,
              cluster_sd: float = 1.0, noise_sd: float = 0.3, diff_cluster_sd: float = 0.2,
              diff_noise_sd: float = 0.1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A study: per offset a large common level (both controllers), a per-offset effect on the
    difference and per-seed noise; returns (bsmc, bfsmc, clusters)."""
    level = rng.normal(10.0, cluster_sd, size=k)[:, None] + rng.normal(0, noise_sd, (k, s))
    d = true_diff + rng.normal(0, diff_cluster_sd, size=k)[:, None] + rng.normal(
        0, diff_noise_sd, (k, s))
    clusters = np.repeat(np.arange(k), s)
    return level.ravel(), (level + d).ravel(), clusters


def test_t_interval_matches_scipy() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(2.0, 3.0, size=11)
    for c in (0.8, 0.95, 0.99):
        lo, hi = stats.t_interval(x, c)
        ref = sps.t.interval(c, x.size - 1, loc=x.mean(), scale=sps.sem(x))
        assert lo == pytest.approx(ref[0], rel=1e-12)
        assert hi == pytest.approx(ref[1], rel=1e-12)


def test_compare_paired_t_interval_is_on_the_offset_means() -> None:
    rng = np.random.default_rng(2)
    b, f, c = synthetic(rng, k=9, s=4, true_diff=0.3)
    res = stats.compare_paired(b, f, c, np.random.default_rng(0), confidence=0.9)
    means = (f - b).reshape(9, 4).mean(axis=1)
    ref = sps.t.interval(0.9, 8, loc=means.mean(), scale=sps.sem(means))
    assert res.ci_t == pytest.approx(ref, rel=1e-12)
    assert res.mean_diff == pytest.approx((f - b).mean(), rel=1e-12)
    assert res.rel_diff == pytest.approx((f - b).mean() / b.mean(), rel=1e-12)
    assert res.n == 36 and res.n_offsets == 9 and res.confidence == 0.9


def coverage(true_diff: float, n_studies: int = 300, n_boot: int = 800) -> tuple[float, float]:
    rng = np.random.default_rng(123)
    hit_b = hit_t = 0
    for _ in range(n_studies):
        b, f, c = synthetic(rng, true_diff=true_diff)
        r = stats.compare_paired(b, f, c, rng, n_boot=n_boot)
        hit_b += r.ci[0] <= true_diff <= r.ci[1]
        hit_t += r.ci_t[0] <= true_diff <= r.ci_t[1]
    return hit_b / n_studies, hit_t / n_studies


def test_coverage_of_both_intervals_is_near_nominal() -> None:
    """~95 % of the intervals cover the true mean difference over many synthetic studies
    (17 offsets x 5 seeds, the default design, with a per-offset effect on the difference:
    an interval that resampled seeds instead of offsets would be far too narrow)."""
    cov_b, cov_t = coverage(0.25)
    assert 0.90 <= cov_b <= 0.985, cov_b
    assert 0.91 <= cov_t <= 0.985, cov_t


def test_bootstrap_resamples_offsets_not_draws() -> None:
    """With the spread in the offset effect, the cluster interval is about as wide as the t
    interval of the offset means; resampling draws would make it ~sqrt(seeds) narrower."""
    rng = np.random.default_rng(5)
    b, f, c = synthetic(rng, diff_cluster_sd=1.0, diff_noise_sd=0.01)
    r = stats.compare_paired(b, f, c, np.random.default_rng(0))
    w_b = r.ci[1] - r.ci[0]
    w_t = r.ci_t[1] - r.ci_t[0]
    assert 0.7 < w_b / w_t < 1.3
    per_draw = stats.cluster_bootstrap(f - b, np.arange(b.size), np.random.default_rng(0))
    assert (per_draw[1] - per_draw[0]) < 0.6 * w_b  # what the planted bug would give


def test_pairing_removes_the_common_offset_level() -> None:
    """A small, consistent improvement under a large per-offset level: only a paired
    difference sees it (an unpaired comparison of the two samples would not)."""
    rng = np.random.default_rng(7)
    b, _, c = synthetic(rng, cluster_sd=5.0, noise_sd=1.0)
    f = b - 0.05 + rng.normal(0, 0.01, b.size)
    r = stats.compare_paired(b, f, c, np.random.default_rng(0))
    assert r.verdict == "BFSMC better"
    assert r.ci[1] < 0
    unpaired = stats.t_interval(f, 0.95)[1] - stats.t_interval(b, 0.95)[0]
    assert unpaired > 0  # unpaired, the intervals overlap: no verdict


def test_negative_control_identical_controllers() -> None:
    rng = np.random.default_rng(3)
    b, _, c = synthetic(rng)
    r = stats.compare_paired(b, b.copy(), c, np.random.default_rng(0))
    assert r.mean_diff == 0.0 and r.ci == (0.0, 0.0)
    assert r.verdict == "no difference"


def test_negative_control_same_distribution_rarely_ranks() -> None:
    """Two controllers with the same distribution: "no difference" in ~95 % of studies."""
    rng = np.random.default_rng(11)
    verdicts = [stats.compare_paired(*synthetic(rng), rng, n_boot=800).verdict
                for _ in range(200)]
    share = verdicts.count("no difference") / len(verdicts)
    assert share >= 0.9, share


def test_verdict_follows_the_interval_sign() -> None:
    rng = np.random.default_rng(4)
    b, f, c = synthetic(rng, true_diff=-2.0)
    assert stats.compare_paired(b, f, c, rng).verdict == "BFSMC better"
    b, f, c = synthetic(rng, true_diff=2.0)
    assert stats.compare_paired(b, f, c, rng).verdict == "BSMC better"
    assert stats.verdict((-1.0, -0.1), 0, 0, 10) == "BFSMC better"
    assert stats.verdict((0.1, 1.0), 0, 0, 10) == "BSMC better"
    assert stats.verdict((-0.1, 0.1), 0, 0, 10) == "no difference"
    assert stats.verdict((-1.0, 0.0), 0, 0, 10) == "no difference"  # 0 is inside
    assert stats.verdict((math.nan, math.nan), 0, 0, 10) == "too few pairs"


def test_failures_are_not_ranked() -> None:
    assert stats.verdict((-1.0, -0.5), 6, 0, 10) == "BSMC fails (6/10)"
    assert stats.verdict((-1.0, -0.5), 0, 7, 10) == "BFSMC fails (7/10)"
    assert stats.verdict((-1.0, -0.5), 6, 9, 10) == "both fail"
    assert stats.verdict((-1.0, -0.5), 5, 5, 10) == "BFSMC better"  # half is not more


def test_failed_pairs_are_left_out_and_counted() -> None:
    rng = np.random.default_rng(8)
    b, f, c = synthetic(rng, k=6, s=3, true_diff=-1.0)
    fb = np.zeros(b.size, bool)
    ff = np.zeros(b.size, bool)
    fb[0] = True
    ff[[1, 2]] = True
    f2 = f.copy()
    f2[[0, 1, 2]] = 1e6  # what a failed run measured must not move the interval
    r = stats.compare_paired(b, f2, c, np.random.default_rng(0), failed_bsmc=fb,
                             failed_bfsmc=ff)
    ref = stats.compare_paired(b[3:], f[3:], c[3:], np.random.default_rng(0))
    assert (r.failures_bsmc, r.failures_bfsmc, r.n, r.n_draws) == (1, 2, 15, 18)
    assert r.mean_diff == pytest.approx(ref.mean_diff)
    assert r.ci_t == pytest.approx(ref.ci_t)
    assert r.verdict == "BFSMC better"


def test_nonfinite_values_are_counted() -> None:
    b = np.array([1.0, 2.0, 3.0, 4.0])
    f = np.array([0.5, np.nan, 2.5, 3.5])
    r = stats.compare_paired(b, f, [0, 0, 1, 1], np.random.default_rng(0))
    assert r.nonfinite == 1 and r.n == 3


def test_bootstrap_is_repeatable_with_the_seeded_generator() -> None:
    b, f, c = synthetic(np.random.default_rng(9))
    r1 = stats.compare_paired(b, f, c, np.random.default_rng(42))
    r2 = stats.compare_paired(b, f, c, np.random.default_rng(42))
    assert r1 == r2


@pytest.mark.parametrize("level", [0.0, 1.0, -0.5, 1.5, math.nan, True])
def test_confidence_outside_unit_interval_is_rejected(level: float) -> None:
    with pytest.raises(stats.StatsError, match="confidence"):
        stats.compare_paired([1.0, 2.0], [1.0, 2.0], [0, 1], np.random.default_rng(0),
                             confidence=level)


def test_confidence_level_changes_the_width() -> None:
    b, f, c = synthetic(np.random.default_rng(10))
    r80 = stats.compare_paired(b, f, c, np.random.default_rng(0), confidence=0.8)
    r99 = stats.compare_paired(b, f, c, np.random.default_rng(0), confidence=0.99)
    assert (r80.ci[1] - r80.ci[0]) < (r99.ci[1] - r99.ci[0])
    assert (r80.ci_t[1] - r80.ci_t[0]) < (r99.ci_t[1] - r99.ci_t[0])
