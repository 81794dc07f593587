"""Paired comparison statistics: BFSMC - BSMC over the same draws, with a cluster bootstrap.

The draws of a study are clustered: every initial offset is run with several noise seeds, and
the runs of one offset are not independent (the transient, which carries most of the error,
is the offset's). The unit of resampling is therefore the offset, with all its seeds:

* point estimate: the mean of the paired differences d = m_BFSMC - m_BSMC over the valid
  pairs (the pooled mean; with equal cluster sizes it is the mean of the offset means);
* bootstrap interval: offsets are drawn with replacement K times (K = offsets with a valid
  pair), the pooled mean of their pairs is recomputed, B times; the percentile interval at the
  requested level is widened about the point estimate by sqrt(K / (K - 1)), the usual
  small-sample correction of the bootstrap's variance (which is the plug-in variance, biased
  low by (K - 1) / K), so that the coverage at K = 17 offsets is near the nominal level;
* t-interval beside it: the Student t interval of the K per-offset mean differences
  (K - 1 degrees of freedom), i.e. ``scipy.stats.t.interval(c, K - 1, mean, sem)``.

The verdict follows from the bootstrap interval alone; every metric here is lower-is-better:
the interval entirely below 0 says "BFSMC better", entirely above 0 "BSMC better", and an
interval that contains 0 "no difference". A controller that fails in more than half the
draws is not ranked (see :func:`verdict`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BETTER",
    "FAILS",
    "Comparison",
    "StatsError",
    "cluster_bootstrap",
    "compare_paired",
    "t_interval",
    "verdict",
]

BETTER = {"bfsmc": "BFSMC better", "bsmc": "BSMC better"}
NO_DIFFERENCE = "no difference"
BOTH_FAIL = "both fail"
FAILS = "{controller} fails ({k}/{n})"
TOO_FEW = "too few pairs"


class StatsError(ValueError):
    """Bad input to the statistics (a confidence level outside (0, 1), mismatched arrays)."""


def check_confidence(confidence: float) -> float:
    """The confidence level as a float in (0, 1); StatsError otherwise."""
    if isinstance(confidence, bool) or not isinstance(confidence, (int, float)) or not (
            math.isfinite(confidence) and 0.0 < confidence < 1.0):
        raise StatsError(f"--confidence {confidence}: expected a number in (0, 1), e.g. 0.95")
    return float(confidence)


def t_interval(values: ArrayLike, confidence: float = 0.95) -> tuple[float, float]:
    """Student t interval of the mean of ``values`` (n - 1 degrees of freedom).

    Returns (nan, nan) for fewer than 2 values; (m, m) when they are all equal.
    """
    from scipy import stats

    a = np.asarray(values, dtype=np.float64)
    check_confidence(confidence)
    if a.size < 2:
        return (math.nan, math.nan)
    m = float(a.mean())
    sem = float(a.std(ddof=1)) / math.sqrt(a.size)
    if sem == 0.0:
        return (m, m)
    q = float(stats.t.ppf(0.5 + confidence / 2.0, a.size - 1))
    return (m - q * sem, m + q * sem)


def _cluster_sums(values: NDArray[np.float64], clusters: NDArray[np.int64]
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-cluster sums and counts (clusters with no value left out)."""
    ids, inv = np.unique(clusters, return_inverse=True)
    sums = np.bincount(inv, weights=values, minlength=ids.size).astype(np.float64)
    counts = np.bincount(inv, minlength=ids.size).astype(np.float64)
    return sums, counts


def cluster_bootstrap(diff: ArrayLike, clusters: ArrayLike, rng: np.random.Generator, *,
                      confidence: float = 0.95, n_boot: int = 4000,
                      denominator: ArrayLike | None = None) -> tuple[float, float]:
    """Percentile interval of the pooled mean of ``diff``, resampling whole clusters.

    Args:
        diff: one value per draw (e.g. a paired difference).
        clusters: the cluster (offset) of each draw.
        rng: the generator (seeded by the caller: the interval is repeatable).
        confidence: level in (0, 1).
        n_boot: bootstrap resamples.
        denominator: if given, the interval is of sum(diff) / sum(denominator) over the
            resampled clusters (a ratio estimator, e.g. the relative difference).

    Returns:
        (lo, hi), widened about the point estimate by sqrt(K / (K - 1)) (module docstring);
        (nan, nan) with fewer than 2 clusters.
    """
    check_confidence(confidence)
    d = np.asarray(diff, dtype=np.float64)
    c = np.asarray(clusters, dtype=np.int64)
    if d.shape != c.shape:
        raise StatsError(f"diff {d.shape} and clusters {c.shape}: expected the same shape")
    s_d, counts = _cluster_sums(d, c)
    k = s_d.size
    if k < 2:
        return (math.nan, math.nan)
    if denominator is None:
        s_b = counts
    else:
        s_b, _ = _cluster_sums(np.asarray(denominator, dtype=np.float64), c)
    point = float(s_d.sum() / s_b.sum())
    idx = rng.integers(0, k, size=(n_boot, k))
    with np.errstate(divide="ignore", invalid="ignore"):
        boot = s_d[idx].sum(axis=1) / s_b[idx].sum(axis=1)
    alpha = 1.0 - confidence
    boot = boot[np.isfinite(boot)]  # a ratio over clusters whose denominators are all 0
    if boot.size == 0:
        return (math.nan, math.nan)
    lo, hi = np.quantile(boot, (alpha / 2.0, 1.0 - alpha / 2.0))
    inflate = math.sqrt(k / (k - 1))
    return (point + inflate * (float(lo) - point), point + inflate * (float(hi) - point))


def verdict(ci: tuple[float, float], failures_bsmc: int, failures_bfsmc: int,
            n_draws: int, labels: tuple[str, str] = ("BSMC", "BFSMC")) -> str:
    """The row's verdict (module docstring): failures first, then the interval's sign.

    A controller that fails in more than half of the ``n_draws`` draws is not ranked:
    "BSMC fails (k/n)", "BFSMC fails (k/n)", or "both fail". Otherwise the interval decides;
    a non-finite interval (fewer than 2 offsets with a valid pair) says "too few pairs".
    ``labels`` name the first and the second controller (the difference is second - first;
    e.g. ``("BSMC", "ABSMC")`` for the adaptive loop against its fixed-gain base).
    """
    first, second = labels
    half = n_draws / 2.0
    fb, ff = failures_bsmc > half, failures_bfsmc > half
    if fb and ff:
        return BOTH_FAIL
    if fb:
        return FAILS.format(controller=first, k=failures_bsmc, n=n_draws)
    if ff:
        return FAILS.format(controller=second, k=failures_bfsmc, n=n_draws)
    lo, hi = ci
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return TOO_FEW
    if hi < 0.0:
        return f"{second} better"
    if lo > 0.0:
        return f"{first} better"
    return NO_DIFFERENCE


@dataclass(frozen=True)
class Comparison:
    """One experiment x metric: the paired difference BFSMC - BSMC over the valid pairs.

    Attributes:
        mean_diff: mean of d = BFSMC - BSMC over the valid pairs.
        ci: bootstrap interval of mean_diff at ``confidence`` (cluster = offset).
        ci_t: t-interval of the per-offset mean differences.
        n: valid pairs (neither run failed, both values finite).
        n_offsets: offsets with at least one valid pair.
        n_draws: draws (pairs) in the experiment.
        mean_bsmc, mean_bfsmc: the controllers' means over the valid pairs.
        rel_diff: mean_diff / mean_bsmc (sum d / sum BSMC over the valid pairs).
        rel_ci: bootstrap interval of rel_diff (the ratio resampled by offset).
        failures_bsmc, failures_bfsmc: draws in which that controller's run failed.
        nonfinite: pairs left out because a value was not finite (neither run failed).
        confidence: the interval's level.
        verdict: see :func:`verdict`.
    """

    mean_diff: float
    ci: tuple[float, float]
    ci_t: tuple[float, float]
    n: int
    n_offsets: int
    n_draws: int
    mean_bsmc: float
    mean_bfsmc: float
    rel_diff: float
    rel_ci: tuple[float, float]
    failures_bsmc: int
    failures_bfsmc: int
    nonfinite: int
    confidence: float
    verdict: str

    def as_dict(self) -> dict[str, object]:
        """Plain builtins (tuples as lists)."""
        out = asdict(self)
        for k in ("ci", "ci_t", "rel_ci"):
            out[k] = list(out[k])
        return out


def compare_paired(bsmc: Sequence[float] | ArrayLike, bfsmc: Sequence[float] | ArrayLike,
                   clusters: Sequence[int] | ArrayLike, rng: np.random.Generator, *,
                   failed_bsmc: ArrayLike | None = None, failed_bfsmc: ArrayLike | None = None,
                   confidence: float = 0.95, n_boot: int = 4000,
                   labels: tuple[str, str] = ("BSMC", "BFSMC")) -> Comparison:
    """Compare two controllers on the same draws (module docstring). ``bsmc`` is the first
    controller, ``bfsmc`` the second (d = second - first), whatever they are: ``labels`` name
    them in the verdict (:func:`verdict`).

    Args:
        bsmc, bfsmc: the metric per draw, in the same draw order (index i is the same offset
            and noise seed for both).
        clusters: each draw's offset (cluster) index.
        rng: seeded generator of the bootstrap.
        failed_bsmc, failed_bfsmc: per draw, whether that controller's run failed (such
            pairs are left out of the interval and counted).
        confidence: level in (0, 1).
        n_boot: bootstrap resamples.

    Raises:
        StatsError: arrays of different lengths, or a confidence level outside (0, 1).
    """
    check_confidence(confidence)
    b = np.asarray(bsmc, dtype=np.float64)
    f = np.asarray(bfsmc, dtype=np.float64)
    c = np.asarray(clusters, dtype=np.int64)
    n_draws = b.size
    fb = np.zeros(n_draws, bool) if failed_bsmc is None else np.asarray(failed_bsmc, bool)
    ff = np.zeros(n_draws, bool) if failed_bfsmc is None else np.asarray(failed_bfsmc, bool)
    if not (b.shape == f.shape == c.shape == fb.shape == ff.shape) or b.ndim != 1:
        raise StatsError(f"paired values: shapes {b.shape}, {f.shape}, clusters {c.shape}, "
                         f"failures {fb.shape}, {ff.shape}: expected equal 1-D shapes")
    ok_runs = ~(fb | ff)
    finite = np.isfinite(b) & np.isfinite(f)
    valid = ok_runs & finite
    d = f[valid] - b[valid]
    cv = c[valid]
    n = int(valid.sum())
    nan = math.nan
    if n:
        mean_diff = float(d.mean())
        mean_b = float(b[valid].mean())
        mean_f = float(f[valid].mean())
        rel = mean_diff / mean_b if mean_b != 0 else nan
        sums, counts = _cluster_sums(d, cv)
        ci_t = t_interval(sums / counts, confidence)
        ci = cluster_bootstrap(d, cv, rng, confidence=confidence, n_boot=n_boot)
        rel_ci = (cluster_bootstrap(d, cv, rng, confidence=confidence, n_boot=n_boot,
                                    denominator=b[valid]) if mean_b != 0 else (nan, nan))
        n_off = int(sums.size)
    else:
        mean_diff = mean_b = mean_f = rel = nan
        ci = ci_t = rel_ci = (nan, nan)
        n_off = 0
    k_b, k_f = int(fb.sum()), int(ff.sum())
    return Comparison(
        mean_diff=mean_diff, ci=ci, ci_t=ci_t, n=n, n_offsets=n_off, n_draws=n_draws,
        mean_bsmc=mean_b, mean_bfsmc=mean_f, rel_diff=rel, rel_ci=rel_ci,
        failures_bsmc=k_b, failures_bfsmc=k_f, nonfinite=int((ok_runs & ~finite).sum()),
        confidence=confidence, verdict=verdict(ci, k_b, k_f, n_draws, labels))
