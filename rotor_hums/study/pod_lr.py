"""The likelihood-ratio confidence bound of a90 for hit/miss data (MIL-HDBK-1823A, 2009,
appendix G: the handbook's ``mh1823`` software bounds POD(a) by the likelihood ratio; the
Wald band of :mod:`rotor_hums.study.pod` is kept beside it).

The model is the handbook's logit on log size, ``POD(a) = expit(b0 + b1 ln a)``, written in
the quantity bounded: ``eta = logit(0.9) + b1 (ln a - x90)``, ``x90 = ln a90``. The profile
log-likelihood ``l_p(x90) = max_{b1 > 0} l(x90, b1)``; the two-sided ``1 - 2 alpha``
likelihood-ratio interval of ``x90`` is ``{x90 : 2 (l_max - l_p(x90)) <= chi2_1(1 - 2
alpha)}`` and its upper end, exponentiated, is a90/95 (``alpha`` = 0.05: the critical value
``chi2_1(0.90)`` = 2.706, the one-sided 95 % bound). It is the largest size at which the
likelihood-ratio lower bound of POD(a) still reaches 0.9: POD(a) = 0.9 exactly when
x90 = ln a, so the likelihood-ratio test of one is the test of the other.

Nearly separated data (a steep fit, hits and misses barely overlapping) make the Wald
band meaningless (its standard errors blow up); the profile stays bounded by the data.
When the upper end lies beyond the largest size tested the bound is reported as "> the
largest size tested", never as a number outside the tested sizes.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import brentq, minimize_scalar
from scipy.special import log_expit, logit
from scipy.stats import chi2

__all__ = ["log_likelihood", "lr_upper_x90", "profile_log_likelihood"]

#: the slope search range, ln b1 (b1 in 1/ln-size units): from nearly flat to a step over
#: 1e-6 of ln a, far past any finite-sample fit
LOG_SLOPE_RANGE = (-12.0, 14.0)


def log_likelihood(x, hit, x90: float, b1: float, level: float = 0.9) -> float:
    """Bernoulli log-likelihood of hits ``hit (n,)`` at ln sizes ``x (n,)`` under
    ``eta = logit(level) + b1 (x - x90)`` (module docstring)."""
    eta = logit(level) + b1 * (np.asarray(x, float) - x90)
    return float(np.sum(np.where(np.asarray(hit, bool), log_expit(eta), log_expit(-eta))))


def profile_log_likelihood(x, hit, x90: float, level: float = 0.9) -> float:
    """``max_{b1 > 0} l(x90, b1)`` (a bounded one-dimensional search on ln b1)."""
    def neg(lb):
        return -log_likelihood(x, hit, x90, float(np.exp(lb)), level)
    res = minimize_scalar(neg, bounds=LOG_SLOPE_RANGE, method="bounded",
                          options={"xatol": 1e-7})
    return float(-res.fun)


def lr_upper_x90(x, hit, x90_hat: float, ll_max: float, level: float = 0.9,
                 confidence: float = 0.95, limit: float | None = None) -> float:
    """Upper end of the likelihood-ratio interval of ``x90 = ln a90`` (module docstring):
    the ``x90 > x90_hat`` where ``2 (ll_max - l_p(x90))`` reaches ``chi2_1(2 confidence -
    1)``. ``inf`` when it is not reached by ``limit`` (default: the largest ln size plus
    the span of ln sizes tested)."""
    x = np.asarray(x, float)
    hit = np.asarray(hit, bool)
    crit = float(chi2.ppf(2.0 * confidence - 1.0, 1))
    span = max(float(x.max() - x.min()), 1e-6)
    top = float(x.max() + span) if limit is None else float(limit)

    def g(v):
        return 2.0 * (ll_max - profile_log_likelihood(x, hit, v, level)) - crit
    if g(top) < 0:
        return float("inf")
    lo = x90_hat
    if g(lo) >= 0:                  # the fit's own a90 (a numerically flat maximum)
        return float(lo)
    return float(brentq(g, lo, top, xtol=1e-9))
