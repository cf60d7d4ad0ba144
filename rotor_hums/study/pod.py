"""Hit/miss probability of detection (POD) as in MIL-HDBK-1823A, chapter 3 and its
appendix on hit/miss analysis, and false-alarm rates.

**POD.** ``POD(a) = 1 / (1 + exp(-(b0 + b1 ln a)))``, fitted by maximum likelihood
(``statsmodels`` ``Logit``: the handbook's logit link on log size). ``a50`` and ``a90``
are where the fitted curve crosses 0.5 and 0.9. The lower one-sided 95 % confidence band
by the likelihood ratio (:mod:`rotor_hums.study.pod_lr`: the upper end of the profile
likelihood interval of a90, the handbook's bound for hit/miss data); ``a90/95`` is where it
reaches 0.9. The Wald band on the linear predictor, ``eta(x) - z se(x)`` with ``se(x)^2 =
[1 x] V [1 x]^T`` (V the parameters' covariance, ``z`` = 1.645), is kept beside it
(``a90_95_wald``): closed-form, but an artifact where hits and misses barely overlap (its
standard errors blow up). A bound beyond the sizes tested is reported as a bound.

The maximum likelihood estimate exists only when hits and misses overlap in size. When
they do not (every size up to some ``a`` missed, every size above it hit: the data
*separate*, as a sharp detection threshold with too coarse a size grid gives) no curve is
fitted and the report says so; the handbook's fallback is then quoted instead: the
smallest size above which the pooled hits demonstrate 90 % at 95 % confidence by the exact
(Clopper-Pearson) binomial bound -- 29 hits of 29 is the classic case. It assumes the POD
does not fall with size.

**False alarms.** Alarms ``k`` over ``T`` flight hours: rate ``k / T`` with the exact
(Garwood) two-sided Poisson interval ``[chi2(a/2; 2k) / 2, chi2(1 - a/2; 2k + 2) / 2] / T``
and the one-sided upper bound ``chi2(1 - a; 2k + 2) / 2 / T`` (3.0 / T at k = 0).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.special import expit, logit
from scipy.stats import beta, chi2, norm

from .pod_lr import lr_upper_x90
from .rates import poisson_upper

#: the POD level and the confidence of a90/95
POD_LEVEL = 0.9
CONFIDENCE = 0.95


@dataclass
class PodFit:
    """The POD of one fault kind at one noise level.

    ``method``: 'logit' (a fitted curve), 'separated' (no overlap of hits and misses: the
    binomial bound only), 'no hits', 'all hits' or 'decreasing' (a fitted slope <= 0: no
    POD curve). Sizes in the kind's unit; ``a90_95`` inf when the band never reaches 0.9
    (then ``a90_95_bound`` may still give a binomial bound); ``extrapolated`` when a90/95
    lies above the largest size tested.
    """

    n: int
    hits: int
    method: str
    size_range: tuple
    b0: float = float("nan")
    b1: float = float("nan")
    cov: np.ndarray = field(default_factory=lambda: np.full((2, 2), np.nan))
    a50: float = float("nan")
    a90: float = float("nan")
    a90_95: float = float("nan")
    a90_95_bound: float = float("nan")
    extrapolated: bool = False
    #: separated data: the largest size missed and the smallest hit (the POD steps
    #: from 0 to 1 between them)
    step: tuple = (float("nan"), float("nan"))
    #: a90/95 by the lower Wald band (``a90_95`` is the likelihood-ratio bound)
    a90_95_wald: float = float("nan")

    @property
    def fitted(self) -> bool:
        return self.method == "logit"

    def pod(self, a) -> np.ndarray:
        """The fitted POD at sizes ``a`` (NaN without a fit)."""
        x = np.log(np.asarray(a, float))
        return expit(self.b0 + self.b1 * x) if self.fitted else np.full(x.shape, np.nan)

    def pod_lower(self, a, confidence: float = CONFIDENCE) -> np.ndarray:
        """The lower one-sided confidence band of the POD at sizes ``a``."""
        x = np.log(np.asarray(a, float))
        if not self.fitted:
            return np.full(x.shape, np.nan)
        z = norm.ppf(confidence)
        V = self.cov
        se = np.sqrt(V[0, 0] + 2 * V[0, 1] * x + V[1, 1] * x * x)
        return expit(self.b0 + self.b1 * x - z * se)

    def summary(self) -> str:
        """``a90/95`` (likelihood ratio) as text: the value within the sizes tested, a
        bound ('> largest size tested', '< smallest'), or the binomial bound."""
        if self.fitted and np.isfinite(self.a90_95):
            return _within(self.a90_95, self.size_range)
        if np.isfinite(self.a90_95_bound):
            return f"<= {self.a90_95_bound:.3g} ({self.method}, binomial)"
        if self.method == "separated":
            return f"step in ({self.step[0]:.3g}, {self.step[1]:.3g}] (separated)"
        if self.method == "all hits":
            return f"< {self.size_range[0]:.3g} (all hit)"
        if self.fitted:
            return f"> {self.size_range[1]:.3g} (largest size tested)"
        return f"> {self.size_range[1]:.3g} ({self.method})"


    def summary_wald(self) -> str:
        """``a90/95`` by the Wald band, as :meth:`summary` (a fitted curve only)."""
        if not self.fitted:
            return "-"
        if not np.isfinite(self.a90_95_wald):
            return f"> {self.size_range[1]:.3g} (band below 0.9)"
        return _within(self.a90_95_wald, self.size_range)


def _within(a: float, size_range: tuple) -> str:
    """A size as text, or a bound when it lies outside the sizes tested."""
    lo, hi = size_range
    if a > hi:
        return f"> {hi:.3g} (largest size tested)"
    if a < lo:
        return f"< {lo:.3g} (smallest size tested)"
    return f"{a:.3g}"


def clopper_pearson_lower(k: int, n: int, confidence: float = CONFIDENCE) -> float:
    """One-sided lower ``confidence`` bound of a binomial proportion after ``k`` of ``n``
    (exact; all of n: ``(1 - confidence)^(1/n)``, 0.9 at n = 29 for 95 %)."""
    if n <= 0 or k <= 0:
        return 0.0
    return float(beta.ppf(1.0 - confidence, k, n - k + 1))


def binomial_bound(size, hit, level: float = POD_LEVEL,
                   confidence: float = CONFIDENCE) -> float:
    """The smallest tested size ``a`` at which the hits of every size >= ``a``, pooled,
    have a lower ``confidence`` bound >= ``level`` (NaN when none has)."""
    size, hit = np.asarray(size, float), np.asarray(hit, bool)
    best = float("nan")
    for a in np.unique(size)[::-1]:
        sel = size >= a
        if clopper_pearson_lower(int(hit[sel].sum()), int(sel.sum()), confidence) >= level:
            best = float(a)
    return best


def band_crossing(b0: float, b1: float, cov: np.ndarray, level: float = POD_LEVEL,
                  confidence: float = CONFIDENCE) -> float:
    """ln a where the lower Wald band ``b0 + b1 x - z se(x)`` reaches ``logit(level)``
    (the larger root of the squared equation; inf when the band never reaches it)."""
    z = norm.ppf(confidence)
    d = b0 - logit(level)
    v00, v01, v11 = cov[0, 0], cov[0, 1], cov[1, 1]
    # (d + b1 x)^2 = z^2 (v00 + 2 v01 x + v11 x^2), with d + b1 x >= 0
    qa = b1 * b1 - z * z * v11
    qb = 2.0 * (d * b1 - z * z * v01)
    qc = d * d - z * z * v00
    if qa <= 0:
        return float("inf")
    disc = qb * qb - 4 * qa * qc
    if disc < 0:
        return float("inf")
    x = (-qb + np.sqrt(disc)) / (2 * qa)
    return float(x) if d + b1 * x >= 0 else float("inf")


def fit_pod(size, hit, level: float = POD_LEVEL, confidence: float = CONFIDENCE) -> PodFit:
    """The hit/miss POD of ``hit (n,)`` bool at ``size (n,)`` > 0 (module docstring).

    Raises
    ------
    ValueError
        For no data, sizes <= 0 or non-finite, or mismatched shapes.
    """
    size, hit = np.asarray(size, float).ravel(), np.asarray(hit, bool).ravel()
    if size.shape != hit.shape or size.size == 0:
        raise ValueError(f"need equal, non-empty size and hit arrays, got {size.shape} "
                         f"and {hit.shape}")
    if not np.all(np.isfinite(size)) or np.any(size <= 0):
        raise ValueError("hit/miss sizes must be finite and > 0 (the POD is fitted on ln a)")
    n, k = size.size, int(hit.sum())
    rng = (float(size.min()), float(size.max()))
    bound = binomial_bound(size, hit, level, confidence)
    if k == 0:
        return PodFit(n, k, "no hits", rng)
    if k == n:
        return PodFit(n, k, "all hits", rng, a90_95_bound=bound)
    x = np.log(size)
    if x[~hit].max() <= x[hit].min():
        return PodFit(n, k, "separated", rng, a90_95_bound=bound,
                      step=(float(size[~hit].max()), float(size[hit].min())))
    import statsmodels.api as sm
    X = np.column_stack([np.ones(n), x])
    with np.errstate(over="ignore"):        # exp overflow of nearly separated data: harmless
        res = sm.Logit(hit.astype(float), X).fit(disp=0, method="newton", maxiter=200)
    b0, b1 = (float(v) for v in res.params)
    cov = np.asarray(res.cov_params(), float)
    if not b1 > 0:
        return PodFit(n, k, "decreasing", rng, b0, b1, cov, a90_95_bound=bound)
    a50 = float(np.exp(-b0 / b1))
    a90 = float(np.exp((logit(level) - b0) / b1))
    wald = float(np.exp(band_crossing(b0, b1, cov, level, confidence)))
    lr = float(np.exp(lr_upper_x90(x, hit, float(np.log(a90)), float(res.llf), level,
                                   confidence)))
    return PodFit(n, k, "logit", rng, b0, b1, cov, a50, a90, lr, bound,
                  bool(np.isfinite(lr) and lr > rng[1]), a90_95_wald=wald)


@dataclass(frozen=True)
class AlarmRate:
    """``alarms`` in ``hours`` flown: ``rate`` per hour, the two-sided interval ``low``
    .. ``high`` and the one-sided ``upper`` bound at ``confidence``."""

    alarms: int
    hours: float
    rate: float
    low: float
    high: float
    upper: float
    confidence: float


def alarm_rate(alarms: int, hours: float, confidence: float = CONFIDENCE) -> AlarmRate:
    """The false-alarm rate per flight hour with its exact Poisson intervals (module
    docstring)."""
    k, T = int(alarms), float(hours)
    if k < 0 or not T > 0:
        raise ValueError(f"need alarms >= 0 and hours > 0, got {alarms}, {hours}")
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else chi2.ppf(a / 2, 2 * k) / 2
    hi = chi2.ppf(1 - a / 2, 2 * k + 2) / 2
    up = poisson_upper(k, confidence)
    return AlarmRate(k, T, k / T, float(lo / T), float(hi / T), float(up / T), confidence)
