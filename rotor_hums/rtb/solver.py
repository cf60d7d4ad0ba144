"""RTB solver: discrete, limited weighted least squares, and the learned coefficient update.

Problem, over all regimes at once (shapes as :mod:`rotor_hums.rtb.measurements`): find integer
steps ``k`` ``(N,)`` minimising::

    J(k) = || W (y + A S k) ||^2 + sum_t (mu / L_t)^2 || P k_t ||^2

with ``y`` the stacked measurements ``(R M,)``, ``A`` the stacked coefficients ``(R M, N)``
per unit, ``S`` the step sizes, ``W`` the row weights, and the adjustment cost (``mu`` =
:attr:`Weights.adjustment_per_limit` per whole limit ``L_t`` of type ``t``, ``P`` the
blade-centring matrix, ``k_t`` the steps of type ``t``), subject to the per-blade limit on
the total with what is installed, ``k = 0`` on the no-adjustment blade, and at most
``max_adjustments`` nonzero ``k``.

**The collective gauge.** An equal adjustment of every blade moves nothing (the coefficients
are gauge-free by construction, :class:`InfluenceCoefficients`; so is the cost), so ``J``
is constant along ``k_t + c 1``: the solutions come in classes. The search is over classes:
one pivot blade per type is fixed at 0 (the no-adjustment blade, else the last blade) and
the others are steps relative to it, with the constraint that some integer shift ``c_t``
puts the whole type within its box (:func:`_search`). The class optimum is then written
with the shift that gives the most zero adjustments (then the smallest total).

Method (exact over the stated rules, no heuristics):

* QR of the weighted step-scaled matrix turns ``J`` into ``||R k - z||^2 + const``; a
  depth-first Schnorr-Euchner branch-and-bound (the sphere decoder of integer least squares)
  finds the exact integer optimum ``J*`` (columns in V-BLAST order, :func:`_search_order`).
* Fewest adjustments for the same result: for ``s = 0, 1, ...``, every support of ``s``
  adjustments whose continuous optimum could come within ``tolerance`` of ``sqrt(J*)`` is
  searched exactly (:func:`_best_sparse`; supports holding every blade of one type are left
  out, the gauge making them redundant), and the first ``s`` with a solution within
  ``tolerance`` gives the chosen one (the best of that size). A ``max_adjustments`` below
  the optimum's count replaces ``J*`` by the best over supports of at most that size.
* **Within reach**: the weighted least-squares optimum answers "what is closest in the
  weighted sense", not "can the limits be met". When its prediction misses the acceptance
  limits, the same discrete rule is solved again with the vibration and track rows weighted
  up (:data:`REACH_WEIGHT_SCALES`), and the admissible combination whose prediction has the
  smallest worst ratio to a limit (:func:`worst_limit_ratio`) is kept; when it is within the
  limits, or misses them by at most ``reach_margin`` (:data:`REACH_MARGIN`, the linear
  prediction's measured error on a rotor far from the one the coefficients were computed
  about), it is the solution offered (``chosen_by = "limits"`` when it is not the
  least-squares optimum) and ``reachable``. Otherwise the least-squares optimum stays the
  solution and ``reachable`` is False: out of reach.
* A tiny ridge (1e-10 of the mean squared column norm) keeps ``R`` regular against
  coefficients with null columns; it only breaks exact ties toward smaller steps. The
  continuous reference optimum is the minimum-norm least-squares solution (SVD) of the
  measurement part alone.
"""
from __future__ import annotations

import itertools
import threading
from dataclasses import dataclass

import numpy as np

from .measurements import (
    TRACK_SPLIT_LIMIT_IN,
    VIBRATION_LIMIT_IPS,
    AdjustmentType,
    InfluenceCoefficients,
    Measurements,
    Weights,
    passes_limits,
    track_split_in,
    within_limits,
)

__all__ = ["Solution", "solve", "update_coefficients", "DEFAULT_TOLERANCE",
           "CONFIDENCE_SAMPLES", "DEFAULT_MEASUREMENT_NOISE", "REACH_WEIGHT_SCALES", "REACH_MARGIN",
           "worst_limit_ratio"]

#: a sparser solution counts as "the same result" when its weighted residual norm exceeds the
#: best by at most this (with the default :class:`Weights`, in acceptance limits: 5 % of a limit)
DEFAULT_TOLERANCE = 0.05
#: Monte-Carlo samples of the coefficient uncertainty behind :attr:`Solution.confidence`
CONFIDENCE_SAMPLES = 2000
#: 1-sigma noise of one measurement row in acceptance limits (0.01 ips, 0.0125 in), the
#: prior's scale in :func:`update_coefficients` (assumption: a fielded system's repeatability
#: from one flight to the next; the physics itself has none)
DEFAULT_MEASUREMENT_NOISE = 0.05
#: the within-reach search's row-weight scales ``(vibration, track)``, each a factor on the
#: weights of the solve (default :class:`Weights`: per acceptance limit). Assumption: the
#: least-squares optimum misses the limits when one kind (vibration or track) is traded
#: against the other or against the adjustment cost; weighting the missing kind up to 5x
#: covers the trades seen over the mis-rig Monte-Carlo (docs/rtb.md, *Out of reach*); each
#: scale is one more least-squares solve (about 0.2 s)
REACH_WEIGHT_SCALES = ((2.0, 1.0), (3.0, 1.0), (5.0, 1.0), (1.0, 2.0), (1.0, 3.0),
                       (1.0, 5.0), (2.0, 2.0), (3.0, 3.0), (5.0, 5.0), (3.0, 2.0),
                       (2.0, 3.0))
#: how far (fraction of the limit) the best linear prediction may miss the acceptance limits
#: and still be offered as within reach (WARN, fly and re-measure) rather than out of reach
#: (ERROR). The linear model (coefficients about the unadjusted rotor) errs on a rotor far
#: from it: over the mis-rig Monte-Carlo (docs/rtb.md, *Out of reach*; seed 0) the flown
#: worst ratio of a first solution was 0.45-1.23 times its linear prediction (n = 50). Assumption:
#: 0.3 (a prediction up to 1.3 of a limit is offered, WARN) keeps ERROR for rotors the
#: flown first solution left out of limits there while taking in the ones it brought within
REACH_MARGIN = 0.3
#: branch-and-bound nodes one :func:`solve` may visit in all, its within-reach re-solves
#: included (about 5 s of CPU at ~5 us a node in this pure-Python search). Measured: 48-591
#: nodes on five random mis-rigs, 9999 on the mis-rig whose least-squares optimum misses the
#: limits (all its re-solves); a rotor far outside the per-blade box (a mistrack of 1.5x the
#: pitch-link limit) kept the unbounded sphere decoder running for more than 10 minutes.
#: Past the budget each search keeps the best admissible solution found so far (at least its
#: first, nearest-first descent) and the solution says ``search_complete = False``
SEARCH_NODE_BUDGET = 1_000_000
_RIDGE = 1e-10
_SVD_RCOND = 1e-9


@dataclass(frozen=True)
class Solution:
    """A recommended RTB adjustment and its predicted outcome.

    Attributes
    ----------
    adjustments : tuple of AdjustmentType
        the ``T`` adjustment types (axis 0 of the arrays below).
    steps : ndarray of int, (T, B)
        recommended adjustment in steps (sign: as the coefficients' unit).
    amounts : ndarray, (T, B)
        the same in physical units (``steps * step``).
    continuous_steps : ndarray, (T, B)
        the unlimited continuous weighted least-squares optimum in steps (minimum norm; zero
        on the no-adjustment blade), for reference.
    predicted : Measurements
        predicted after-values ``measured + C @ amounts`` per regime and channel.
    residual : float
        weighted residual norm after, ``||W (y + A x)||`` (default weights: in acceptance limits).
    initial_residual : float
        the same before any adjustment, ``||W y||``.
    objective : float
        what the solver minimises, ``sqrt(residual^2 + adjustment cost^2)`` (the cost:
        :attr:`~rotor_hums.rtb.measurements.Weights.adjustment_per_limit`).
    best_objective : float
        the best objective over all admissible discrete solutions (before the sparsity rule;
        ``objective <= best_objective + tolerance`` when ``chosen_by`` is
        ``"least_squares"``).
    reduction : float
        fraction of the initial weighted norm removed, ``1 - residual / initial_residual``.
    confidence : float
        probability that the after-values meet the acceptance limits in every regime, if each
        coefficient is off by an independent Gaussian error of ``relative_uncertainty`` times
        its magnitude (Monte Carlo, fixed seed, linear model; measurement noise not included).
    condition_number : float
        2-norm condition number of the weighted step-scaled matrix of the adjustable
        variables (over its nonzero singular values; see ``rank``).
    rank : int
        numerical rank of that matrix (less than the number of adjustable variables when the
        collective gauge or another null direction is present).
    n_adjustments : int
        number of nonzero adjustments.
    reachable : bool
        the offered combination's prediction is within the acceptance limits in every
        regime, or misses them by at most the reach margin (:func:`solve`); False: no
        combination the within-reach search tried comes that close (out of reach).
    reach_ratio : float
        the worst ratio of a predicted value to its acceptance limit of the offered solution
        (vibration magnitude over the vibration limit, track split over the split limit, over
        all regimes; <= 1: within limits).
    chosen_by : str
        ``"least_squares"``: the weighted least-squares optimum (fewest adjustments within
        ``tolerance``); ``"limits"``: the least-squares optimum missed the limits and this is
        the within-reach search's combination closest to them.
    search_complete : bool
        every discrete search finished within :data:`SEARCH_NODE_BUDGET` (the solution is
        the exact optimum of the stated rules); False: the budget ran out and the solution
        is the best admissible one found (still within every per-blade limit).
    """

    adjustments: tuple[AdjustmentType, ...]
    steps: np.ndarray
    amounts: np.ndarray
    continuous_steps: np.ndarray
    predicted: Measurements
    residual: float
    initial_residual: float
    objective: float
    best_objective: float
    reduction: float
    confidence: float
    condition_number: float
    rank: int
    n_adjustments: int
    reachable: bool = True
    reach_ratio: float = 0.0
    chosen_by: str = "least_squares"
    search_complete: bool = True

    @property
    def within_limits(self) -> bool:
        """Whether the predicted after-values meet the acceptance limits in every regime."""
        return bool(within_limits(self.predicted).all())

    def adjustment_list(self) -> list[tuple[str, int, float]]:
        """The nonzero adjustments as ``(type name, blade (1-based), amount in the type's
        unit)``, type-major then blade order."""
        return [(a.name, b + 1, float(self.amounts[t, b]))
                for t, a in enumerate(self.adjustments) for b in range(self.amounts.shape[1])
                if self.steps[t, b] != 0]


def _per_variable(value, default: np.ndarray, nt: int, nb: int, name: str) -> np.ndarray:
    """Broadcast a per-type ``(T,)`` or per-(type, blade) ``(T, B)`` setting to ``(N,)``."""
    a = default if value is None else np.asarray(value, dtype=float)
    if a.shape == (nt,):
        a = np.repeat(a[:, None], nb, axis=1)
    if a.shape != (nt, nb):
        raise ValueError(f"{name} shape {a.shape} != (adjustment types {nt},) or {(nt, nb)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has non-finite values")
    return a.reshape(-1)


def _nearest_first(c: float, lo: int, hi: int):
    """The integers of ``[lo, hi]`` in increasing ``|v - c|`` (Schnorr-Euchner order)."""
    if lo > hi:
        return
    v0 = min(max(int(np.floor(c + 0.5)), lo), hi)
    up, dn = v0, v0 - 1
    while up <= hi or dn >= lo:
        if dn < lo or (up <= hi and abs(up - c) <= abs(dn - c)):
            yield up
            up += 1
        else:
            yield dn
            dn -= 1


_SEARCH = threading.local()


class _Budget:
    """Branch-and-bound nodes visited by the searches of one :func:`solve` (per thread)."""

    def __init__(self, limit: int):
        self.limit, self.nodes, self.exhausted = int(limit), 0, False


def _budget() -> _Budget:
    """This thread's search budget (an unlimited one outside :func:`solve`)."""
    b = getattr(_SEARCH, "budget", None)
    return b if b is not None else _Budget(2 ** 62)


def _search(r: np.ndarray, z: np.ndarray, lo: np.ndarray, hi: np.ndarray, bound: float,
            group: np.ndarray | None = None, shift_lo: np.ndarray | None = None,
            shift_hi: np.ndarray | None = None) -> tuple[np.ndarray | None, float]:
    """Exact ``min ||r k - z||^2`` over integer ``k`` (depth-first branch-and-bound in
    Schnorr-Euchner order on upper-triangular ``r`` with positive diagonal); only costs
    below ``bound`` are returned (None if there is none).

    Without groups the box is ``lo <= k <= hi``. A variable of group ``g >= 0``
    (``group[i]``) is instead a value relative to its group's pivot (fixed at 0): the
    constraint is that one integer shift ``c_g`` within ``[shift_lo[g], shift_hi[g]]`` (the
    pivot's own box) puts every variable of the group in its box, ``lo <= k + c_g <= hi``;
    the feasible interval of ``c_g`` narrows as the group's variables are fixed.
    """
    n = len(z)
    rl, zl = r.tolist(), z.tolist()
    lol, hil = lo.astype(int).tolist(), hi.astype(int).tolist()
    gl = [-1] * n if group is None else [int(g) for g in group]
    cmin = [] if shift_lo is None else [int(v) for v in shift_lo]
    cmax = [] if shift_hi is None else [int(v) for v in shift_hi]
    k = [0] * n
    best: list = [None, bound]
    finite = bool(np.isfinite(bound))
    budget = _budget()

    def rec(i: int, partial: float) -> None:
        budget.nodes += 1
        if budget.nodes > budget.limit and (finite or best[0] is not None):
            budget.exhausted = True
            return
        if i < 0:
            if partial < best[1]:
                best[0], best[1] = list(k), partial
            return
        ri = rl[i]
        c = (zl[i] - sum(ri[j] * k[j] for j in range(i + 1, n))) / ri[i]
        g = gl[i]
        if g < 0:
            vlo, vhi = lol[i], hil[i]
        else:
            vlo, vhi = lol[i] - cmax[g], hil[i] - cmin[g]
            saved = (cmin[g], cmax[g])
        for v in _nearest_first(c, vlo, vhi):
            d = ri[i] * (v - c)
            cost = partial + d * d
            if cost >= best[1]:
                break  # candidates come in increasing |v - c|: the rest cost more
            k[i] = v
            if g >= 0:
                cmin[g], cmax[g] = max(saved[0], lol[i] - v), min(saved[1], hil[i] - v)
            rec(i - 1, cost)
        if g >= 0:
            cmin[g], cmax[g] = saved
        k[i] = 0

    rec(n - 1, 0.0)
    return (None if best[0] is None else np.array(best[0], dtype=int)), float(best[1])


def _search_order(g: np.ndarray, eps: float) -> np.ndarray:
    """Column order for the search (V-BLAST): the search fixes the last column first, so
    position ``n-1, n-2, ...`` gets, among the columns left, the one farthest from the span of
    the others (largest triangular diagonal): few candidates at the top of the tree, the
    ill-conditioned directions (e.g. balance weights on opposite blades, which cancel) deep
    in it where a leaf costs one step. Distance^2 of column ``j`` = ``1 / [(G'G)^-1]_jj``."""
    left = list(range(g.shape[1]))
    tail: list[int] = []
    while left:
        gs = g[:, left]
        inv = np.linalg.inv(gs.T @ gs + eps * np.eye(len(left)))
        j = left[int(np.argmin(np.diag(inv)))]
        tail.append(j)
        left.remove(j)
    return np.array(tail[::-1], dtype=int)


def _integer_ls(g: np.ndarray, yw: np.ndarray, lo: np.ndarray, hi: np.ndarray, bound: float,
                group=None, shift_lo=None, shift_hi=None, ordered: bool = False
                ) -> tuple[np.ndarray | None, float]:
    """``min ||yw + g k||`` over the integers of :func:`_search`'s constraints, norms below
    ``bound``; returns ``(k, norm)`` (``(None, inf)`` when none). A ridge ``eps ||k||^2``
    (:data:`_RIDGE` of the mean squared column norm) keeps the triangular factor regular; it
    only breaks exact ties toward smaller steps (the norm returned is unregularised). The
    columns are searched in :func:`_search_order` (``ordered``: they already are)."""
    nf = g.shape[1]
    if nf == 0:
        norm = float(np.linalg.norm(yw))
        return (np.zeros(0, dtype=int), norm) if norm < bound else (None, np.inf)
    eps = _RIDGE * max(float(np.mean(np.sum(g * g, axis=0))), np.finfo(float).tiny)
    if not ordered:
        order = _search_order(g, eps)
        grp = None if group is None else np.asarray(group)[order]
        k, norm = _integer_ls(g[:, order], yw, lo[order], hi[order], bound, grp, shift_lo,
                              shift_hi, ordered=True)
        return (None, norm) if k is None else (k[np.argsort(order)], norm)
    q, rr = np.linalg.qr(np.vstack([g, np.sqrt(eps) * np.eye(nf)]))
    sign = np.sign(np.diag(rr))
    sign[sign == 0] = 1.0
    rr, q = rr * sign[:, None], q * sign[None, :]
    target = np.concatenate([-yw, np.zeros(nf)])
    z = q.T @ target
    const = float(target @ target - z @ z)
    reach = np.maximum(np.abs(lo), np.abs(hi)).astype(float)
    if group is not None:
        reach = reach + np.max(np.abs(np.concatenate([shift_lo, shift_hi])), initial=0)
    # the regularised cost of a solution of norm < bound is below this
    cap = np.inf if not np.isfinite(bound) else \
        bound ** 2 - const + eps * float(reach @ reach)
    k, _ = _search(rr, z, lo, hi, cap * (1 + 1e-12) + 1e-300, group, shift_lo, shift_hi)
    if k is None:
        return None, np.inf
    norm = float(np.linalg.norm(yw + g @ k))
    return (k, norm) if norm < bound else (None, np.inf)


def _confidence(coefficients: InfluenceCoefficients, predicted: Measurements,
                amounts: np.ndarray, seed: int = 0) -> float:
    """P(within limits in every regime) under relative Gaussian coefficient errors (MC)."""
    sig = coefficients.relative_uncertainty
    x = amounts.reshape(-1)
    if sig == 0 or not np.any(x):
        return float(within_limits(predicted).all())
    r, nv = coefficients.vibration_ips_per_unit.shape[:2]
    nb, n = coefficients.n_blades, x.size
    cv = coefficients.vibration_ips_per_unit.reshape(r, nv, n)
    ct = coefficients.track_in_per_unit.reshape(r, nb, n)
    rng = np.random.default_rng(seed)
    s = CONFIDENCE_SAMPLES
    ev = (rng.standard_normal((s, r, nv, n)) + 1j * rng.standard_normal((s, r, nv, n))) \
        * (sig * np.abs(cv) / np.sqrt(2.0))
    et = rng.standard_normal((s, r, nb, n)) * (sig * np.abs(ct))
    et -= et.mean(axis=2, keepdims=True)  # track stays relative to the blade mean
    v = predicted.vibration_ips + ev @ x
    t = predicted.track_in + et @ x
    return float(np.mean(np.all(passes_limits(v, t), axis=1)))


def _adjustment_rows(coefficients: InfluenceCoefficients, mu: float, nb: int) -> np.ndarray:
    """Rows ``(N, N)`` of the adjustment cost in steps: per type, ``mu / max_steps`` times
    the blade-centring matrix (the gauge-free part of the adjustment: the cost is
    gauge-invariant, like the measurements)."""
    centre = np.eye(nb) - 1.0 / nb
    blocks = [(mu / a.max_steps if a.max_steps > 0 else 0.0) * centre
              for a in coefficients.adjustments]
    nt = len(blocks)
    out = np.zeros((nt * nb, nt * nb))
    for t, blk in enumerate(blocks):
        out[t * nb:(t + 1) * nb, t * nb:(t + 1) * nb] = blk
    return out


def _best_class(a: np.ndarray, yw: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                nt: int, nb: int, no_adjust_blade: int | None) -> np.ndarray:
    """The exact best integer solution over all admissible ones, as its sparsest
    representative ``(N,)`` (module docstring: the collective gauge)."""
    pivot = nb - 1 if no_adjust_blade is None else no_adjust_blade - 1
    var = np.array([b != pivot for t in range(nt) for b in range(nb)])
    group = np.repeat(np.arange(nt), nb)[var]
    piv = np.arange(nt) * nb + pivot
    shift_lo, shift_hi = lower[piv], upper[piv]
    kr, _ = _integer_ls(a[:, var], yw, lower[var], upper[var], np.inf, group, shift_lo,
                        shift_hi)
    assert kr is not None   # k = 0 is admissible: a solution always exists
    rel = np.zeros(nt * nb, dtype=int)
    rel[var] = kr
    out = np.zeros(nt * nb, dtype=int)
    for t in range(nt):
        kt = rel[t * nb:(t + 1) * nb]
        lo_t, hi_t = lower[t * nb:(t + 1) * nb], upper[t * nb:(t + 1) * nb]
        c_lo, c_hi = int(np.max(lo_t - kt)), int(np.min(hi_t - kt))
        # the shift with the most zeros, then the smallest total |steps|
        cands = sorted({int(-v) for v in kt if c_lo <= -v <= c_hi} | {min(max(0, c_lo), c_hi)})
        c = min(cands, key=lambda s: (-int(np.sum(kt + s == 0)), int(np.sum(np.abs(kt + s)))))
        out[t * nb:(t + 1) * nb] = kt + c
    return out


def _best_sparse(a: np.ndarray, yw: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 free: np.ndarray, nb: int, s: int, bound: float
                 ) -> tuple[np.ndarray | None, float]:
    """The best integer solution on at most ``s`` adjustments with a norm below ``bound``
    (``(None, inf)`` when none): every support of ``s`` free variables whose continuous
    least-squares norm is below the bound is searched exactly. Supports holding every blade
    of one type are left out (an equal change on all of them is the collective gauge; the
    same result exists on fewer adjustments unless the limits forbid it)."""
    idx = np.flatnonzero(free)
    if s == 0:
        norm = float(np.linalg.norm(yw))
        return (np.zeros(a.shape[1], dtype=int), norm) if norm < bound else (None, np.inf)
    best: tuple[np.ndarray | None, float] = (None, bound)
    for sup in itertools.combinations(idx.tolist(), s):
        types = [v // nb for v in sup]
        if any(types.count(t) == nb for t in set(types)):
            continue
        gs = a[:, sup]
        x = np.linalg.lstsq(gs, -yw, rcond=None)[0]
        if np.linalg.norm(yw + gs @ x) >= best[1]:
            continue          # the continuous optimum bounds every integer one from below
        ks, ns = _integer_ls(gs, yw, lower[list(sup)], upper[list(sup)], best[1])
        if ks is not None and ns < best[1]:
            full = np.zeros(a.shape[1], dtype=int)
            full[list(sup)] = ks
            best = (full, ns)
    return best


def worst_limit_ratio(values: Measurements, vibration_limit_ips: float = VIBRATION_LIMIT_IPS,
                      track_split_limit_in: float = TRACK_SPLIT_LIMIT_IN) -> float:
    """The worst ratio of a value to its acceptance limit over all regimes: the largest of
    every vibration phasor magnitude over ``vibration_limit_ips`` and every track split over
    ``track_split_limit_in`` (<= 1: within limits, as :func:`within_limits`)."""
    return float(max(np.abs(values.vibration_ips).max() / vibration_limit_ips,
                     track_split_in(values.track_in).max() / track_split_limit_in))


def solve(measured: Measurements, coefficients: InfluenceCoefficients,
          weights: Weights | np.ndarray | None = None, limits=None, steps=None,
          no_adjust_blade: int | None = None, max_adjustments: int | None = None,
          tolerance: float = DEFAULT_TOLERANCE, installed=None,
          vibration_limit_ips: float = VIBRATION_LIMIT_IPS,
          track_split_limit_in: float = TRACK_SPLIT_LIMIT_IN,
          reach_margin: float = REACH_MARGIN, reach_search: bool = True) -> Solution:
    """Discrete, limited RTB solution driving ``measured + C @ x`` toward zero in all regimes.

    Parameters
    ----------
    measured : Measurements
        before-values, ``R`` regimes.
    coefficients : InfluenceCoefficients
        the same regimes, channels and blades.
    weights : Weights or ndarray (R, M) or None
        row weights (None: :class:`Weights` defaults, residuals in acceptance limits).
    limits : array_like (T,) or (T, B) of int, or None
        per-blade limit in steps (None: each type's ``max_steps``).
    steps : array_like (T,) or (T, B), or None
        step size in each type's unit, > 0 (None: each type's ``step``).
    no_adjust_blade : int or None
        the blade that is not adjusted (the reference blade), 1-based as a maintainer counts
        (array index ``no_adjust_blade - 1``).
    max_adjustments : int or None
        maximum number of nonzero (type, blade) adjustments.
    tolerance : float
        weighted residual norm by which a sparser solution may exceed the best and still count
        as the same result (>= 0).
    installed : array_like (T, B) or None
        adjustments already on the rotor (earlier solutions), in each type's unit: the
        per-blade limit applies to the total ``installed + new`` (in steps, rounded), so the
        box of the new steps is ``-limit - k_installed <= k <= limit - k_installed`` (moves
        back toward zero always allowed). None: nothing installed.
    vibration_limit_ips, track_split_limit_in : float
        the acceptance limits (> 0) of the within-reach search (module docstring) and of
        :attr:`Solution.reachable`.
    reach_margin : float
        how far (a fraction of the limit, >= 0) the best linear prediction may miss the
        limits and still count as within reach (:data:`REACH_MARGIN`).
    reach_search : bool
        run the within-reach search when the least-squares optimum misses the limits (False:
        always the least-squares optimum; ``reachable`` still as the margin says).

    Returns
    -------
    Solution

    Raises
    ------
    ValueError
        on mismatched layouts or shapes, non-positive steps, negative limits, a blade index out
        of range, a negative ``max_adjustments`` or ``tolerance``, non-positive acceptance
        limits, a negative ``reach_margin``.
    """
    coefficients.check_matches(measured)
    nt, nb = len(coefficients.adjustments), coefficients.n_blades
    r = len(measured.regimes)
    y = measured.stacked()
    m = y.shape[1]
    if weights is None:
        weights = Weights()
    w = weights.rows(r, len(measured.vibration_channels), nb) if isinstance(weights, Weights) \
        else np.asarray(weights, dtype=float)
    if w.shape != (r, m):
        raise ValueError(f"weights shape {w.shape} != (regimes {r}, rows {m})")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be finite and >= 0")
    step = _per_variable(steps, np.repeat(coefficients.steps[:, None], nb, axis=1), nt, nb,
                         "steps")
    if np.any(step <= 0):
        raise ValueError(f"steps must be > 0, got {step.reshape(nt, nb).tolist()}")
    lim = _per_variable(limits, np.repeat(np.array([a.max_steps for a in
                                                    coefficients.adjustments], float)[:, None],
                                          nb, axis=1), nt, nb, "limits")
    if np.any(lim < 0) or np.any(lim != np.round(lim)):
        raise ValueError(f"limits must be integers >= 0, got {lim.reshape(nt, nb).tolist()}")
    if no_adjust_blade is not None and (int(no_adjust_blade) != no_adjust_blade
                                        or not 1 <= no_adjust_blade <= nb):
        raise ValueError(f"no_adjust_blade {no_adjust_blade} out of range 1..{nb} "
                         "(1-based blade number) or None")
    if max_adjustments is not None and max_adjustments < 0:
        raise ValueError(f"max_adjustments must be >= 0, got {max_adjustments}")
    if not (np.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance must be >= 0, got {tolerance}")
    if not (np.isfinite(vibration_limit_ips) and vibration_limit_ips > 0
            and np.isfinite(track_split_limit_in) and track_split_limit_in > 0):
        raise ValueError(f"acceptance limits must be finite and > 0, got vibration "
                         f"{vibration_limit_ips} ips, track split {track_split_limit_in} in")
    if not (np.isfinite(reach_margin) and reach_margin >= 0):
        raise ValueError(f"reach_margin must be finite and >= 0, got {reach_margin}")
    if installed is None:
        k_inst = np.zeros(nt * nb)
    else:
        inst = np.asarray(installed, dtype=float)
        if inst.shape != (nt, nb) or not np.all(np.isfinite(inst)):
            raise ValueError(f"installed must be finite of shape {(nt, nb)}, got {inst.shape}")
        k_inst = np.round(inst.reshape(-1) / step)
    upper = np.maximum(lim - k_inst, 0.0)
    lower = np.minimum(-lim - k_inst, 0.0)

    # representative box of every (type, blade): lower <= k <= upper (installed included)
    free = (upper > 0) | (lower < 0)
    if no_adjust_blade is not None:
        free &= np.tile(np.arange(nb), nt) != no_adjust_blade - 1
        upper = np.where(free, upper, 0.0)
        lower = np.where(free, lower, 0.0)
    mu = (weights if isinstance(weights, Weights) else Weights()).adjustment_per_limit

    def discrete(w: np.ndarray):
        """The chosen steps of the weighted least-squares rule with row weights ``w``, the
        continuous optimum, the condition number, rank and the weighted norms before and
        at the best."""
        a_meas = (w[:, :, None] * coefficients.stacked()).reshape(r * m, nt * nb) * step[None, :]
        a = np.vstack([a_meas, _adjustment_rows(coefficients, mu, nb)])
        yw = np.concatenate([(w * y).reshape(-1), np.zeros(nt * nb)])
        k = np.zeros(nt * nb, dtype=int)
        kc = np.zeros(nt * nb)
        cond, rank = 1.0, 0
        res0 = float(np.linalg.norm(yw))
        rho_best = res0
        if np.any(free):
            g = a_meas[:, free]
            u, sv, vt = np.linalg.svd(g, full_matrices=False)
            keep = sv > _SVD_RCOND * max(sv[0], np.finfo(float).tiny)
            rank = int(keep.sum())
            cond = float(sv[0] / sv[keep][-1]) if rank else np.inf
            kc[free] = -(vt[keep].T @ ((u[:, keep].T @ yw[:r * m]) / sv[keep]))
            kb = _best_class(a, yw, lower, upper, nt, nb, no_adjust_blade)
            if max_adjustments is not None and np.count_nonzero(kb) > max_adjustments:
                best_norm, kb = np.inf, np.zeros(nt * nb, dtype=int)
                for s in range(max_adjustments + 1):
                    ks, ns = _best_sparse(a, yw, lower, upper, free, nb, s, best_norm)
                    if ks is not None:
                        best_norm, kb = ns, ks
            rho_best = float(np.linalg.norm(yw + a @ kb))
            chosen = kb
            for s in range(int(np.count_nonzero(kb))):
                ks, _ = _best_sparse(a, yw, lower, upper, free, nb, s,
                                     rho_best + tolerance + 1e-12)
                if ks is not None:
                    chosen = ks
                    break
            k = chosen
        return k, kc, cond, rank, res0, rho_best, a, yw

    _SEARCH.budget = budget = _Budget(SEARCH_NODE_BUDGET)
    k, kc, cond, rank, res0, rho_best, a, yw = discrete(w)
    limits_in = (vibration_limit_ips, track_split_limit_in)

    def prediction(steps_k: np.ndarray) -> Measurements:
        return measured.with_stacked(y + coefficients.stacked() @ (steps_k * step))

    reachable, chosen_by = True, "least_squares"
    ratio = worst_limit_ratio(prediction(k), *limits_in)
    if ratio > 1.0 and np.any(free) and reach_search:
        nv = len(measured.vibration_channels)
        best_k, best_ratio = k, ratio
        for sv_, st_ in REACH_WEIGHT_SCALES:
            scale = np.concatenate([np.full(2 * nv, sv_), np.full(nb, st_),
                                    np.ones(m - 2 * nv - nb)])
            kw = discrete(w * scale[None, :])[0]
            rw = worst_limit_ratio(prediction(kw), *limits_in)
            if rw < best_ratio - 1e-12:
                best_k, best_ratio = kw, rw
        if best_ratio <= 1.0 + reach_margin:
            # within the limits, or within the linear prediction's error of them: offered
            if best_ratio < ratio:
                k, ratio, chosen_by = best_k, best_ratio, "limits"
        else:
            reachable = False
    elif ratio > 1.0 + reach_margin:
        reachable = False
    _SEARCH.budget = None
    x = k * step
    after = y + (coefficients.stacked() @ x)
    predicted = measured.with_stacked(after)
    res = float(np.linalg.norm(w * after))
    return Solution(
        adjustments=coefficients.adjustments,
        steps=k.reshape(nt, nb),
        amounts=x.reshape(nt, nb),
        continuous_steps=kc.reshape(nt, nb),
        predicted=predicted,
        residual=res,
        initial_residual=res0,
        objective=float(np.linalg.norm(yw + a @ k)),
        best_objective=float(rho_best),
        reduction=1.0 - res / res0 if res0 > 0 else 0.0,
        confidence=_confidence(coefficients, predicted, x),
        condition_number=cond,
        rank=rank,
        n_adjustments=int(np.count_nonzero(k)),
        reachable=reachable,
        reach_ratio=ratio,
        chosen_by=chosen_by,
        search_complete=not budget.exhausted,
    )


def update_coefficients(coefficients: InfluenceCoefficients, before: Measurements,
                        after: Measurements, applied: np.ndarray, forgetting: float = 1.0,
                        measurement_noise: float = DEFAULT_MEASUREMENT_NOISE
                        ) -> InfluenceCoefficients:
    """Refine the coefficients from one measured before/after pair (recursive least squares).

    Every measurement row of every regime shares the same regressor, the applied adjustment
    ``x`` ``(N,)``, so one covariance ``P`` ``(N, N)`` serves all rows (multi-output RLS with
    exponential forgetting ``lambda``)::

        e = (after - before) - A x                    # prediction error, (R, M)
        g = P x / (lambda + x' P x)                   # gain, (N,)
        A <- A + e g'          P <- (P - g x' P) / lambda

    With ``lambda = 1`` this is the exact Bayesian least-squares fit of all pairs so far with
    the starting coefficients as the prior: ``P`` is the coefficient covariance over the
    measurement noise variance, ``P0 = diag((u c_n / sigma)^2)`` with ``u`` the coefficients'
    ``relative_uncertainty``, ``c_n`` the rms over the rows of column ``n`` in acceptance
    limits (default :class:`Weights`) and ``sigma`` = ``measurement_noise`` in the same units.
    A prediction error is thus shared among the applied adjustments in proportion to the
    error each is expected to make (not to its step count: a balance-weight step is tiny).
    ``lambda < 1`` discounts old pairs (and the prior) by ``lambda`` per pair. With ``P``
    fixed it reduces to Broyden's rank-one update. The applied adjustment enters without its
    collective-gauge part (which moves nothing).

    Parameters
    ----------
    coefficients : InfluenceCoefficients
        current coefficients (with the ``covariance`` of earlier updates, or None).
    before, after : Measurements
        measurements before and after the adjustment, same layout.
    applied : ndarray (T, B)
        adjustment applied between them, in physical units (e.g. :attr:`Solution.amounts`).
    forgetting : float
        ``lambda`` in (0, 1].
    measurement_noise : float
        1-sigma noise of a measurement row, in acceptance limits (> 0; sets the prior when
        ``covariance`` is None).

    Returns
    -------
    InfluenceCoefficients
        updated coefficients carrying the updated ``covariance``.
    """
    coefficients.check_matches(before)
    coefficients.check_matches(after)
    nt, nb = len(coefficients.adjustments), coefficients.n_blades
    x = np.asarray(applied, dtype=float)
    if x.shape != (nt, nb):
        raise ValueError(f"applied shape {x.shape} != (adjustment types {nt}, blades {nb})")
    if not np.all(np.isfinite(x)):
        raise ValueError("applied has non-finite values")
    if not 0 < forgetting <= 1:
        raise ValueError(f"forgetting must be in (0, 1], got {forgetting}")
    if not (np.isfinite(measurement_noise) and measurement_noise > 0):
        raise ValueError(f"measurement_noise must be finite and > 0, got {measurement_noise}")
    # the equivalent adjustment without its collective-gauge part (which moves nothing): the
    # regressor stays in the coefficients' gauge-free subspace
    x = (x - x.mean(axis=1, keepdims=True)).reshape(-1)
    a = coefficients.stacked()
    if coefficients.covariance is None:
        r = len(coefficients.regimes)
        w = Weights().rows(r, len(coefficients.vibration_channels), nb)
        rms = np.sqrt(np.mean((w[:, :, None] * a) ** 2, axis=(0, 1)))
        rms = np.maximum(rms, 1e-9 * max(float(rms.max()), np.finfo(float).tiny))
        p = np.diag((max(coefficients.relative_uncertainty, 1e-6) * rms
                     / measurement_noise) ** 2)
    else:
        p = coefficients.covariance
    if not np.any(x):
        return coefficients.with_stacked(a, p / forgetting)
    e = (after.stacked() - before.stacked()) - a @ x
    px = p @ x
    gain = px / (forgetting + x @ px)
    a_new = a + e[:, :, None] * gain[None, None, :]
    p_new = (p - np.outer(gain, px)) / forgetting
    return coefficients.with_stacked(a_new, 0.5 * (p_new + p_new.T))
