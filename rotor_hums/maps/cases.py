"""The cases of a feature-map build: what is solved, and one solve.

For a flight condition the physics (``rotor_sim``) is solved undamaged and with each of
the twelve fault kinds on its default blade(s) at a few magnitudes
(:func:`map_magnitudes`: by default 0.5, 1 and 2 x the paper's value, clipped to the
kind's range), the located kinds (cracks, stiffness defect) at each of
:data:`MAP_LOCATIONS`. :func:`map_cases` lists them (the undamaged rotor and one
:class:`MapCase` per kind, location and magnitude); :func:`solve_case`, a top-level
picklable function, solves one (one trim each, 96 in all by default) into a
:class:`CaseResult`. Each case warm-starts from the undamaged trim of its flight condition,
which every process solves once and keeps (:func:`baseline_solution`), so the cases share
nothing and their results are the same whichever process solved them, in whatever order.
"""
from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rotor_sim.api import RotorSolution, solve_rotor, solve_with_faults
from rotor_sim.fault_study import NONLINEAR_KINDS
from rotor_sim.faults import FAULT_KINDS, LOCATION_RANGE, FaultSpec
from rotor_sim.flight import DEFAULT_ADVANCE_RATIO, DEFAULT_CT_SIGMA, FlightCondition

from ..channels import DEFAULT_LAYOUT, solution_phasors
from .feature_map import entry_id

#: magnitudes of each kind in the map, as multiples of its default (paper) magnitude
MAGNITUDE_FACTORS = (0.5, 1.0, 2.0)
#: centres x/R of the located kinds' entries (every kind's default location, 0.5, is one).
#: All lie within rotor_sim.faults.LOCATION_RANGE (0.1-0.95), and the longest segment, the
#: stiffness defect's 7.7 % of R, fits whole at every one: 0.1615-0.2385 R at 0.2 (outboard
#: of the 0.15 R root cut-out) to 0.8615-0.9385 R at 0.9; nothing is clipped. Every 0.05 R:
#: with 0.15 R steps, linear interpolation between stations left off-station faults
#: misnamed or unexplained (noiseless at mu 0.3: a stiffness defect at 0.88 R named a
#: compound crack, a compound crack at 0.72 R a poor match, 22 % unexplained); at 0.05 R
#: the location is found within 0.01-0.05 R and the magnitude within 2 %
MAP_LOCATIONS = tuple(round(0.2 + 0.05 * i, 2) for i in range(15))
#: harmonics 0..N_HARMONICS per revolution in a map
N_HARMONICS = 8




#: kinds whose signature is far from linear in the magnitude (Coulomb friction, freeplay,
#: the track split's pitch): mapped at DENSE_FACTORS too. With 0.5 / 1 / 2 x only, a
#: friction of 1.5 x its default was estimated 7 % low and the path's interpolation error
#: (~0.2-1 % of its largest entry, in other harmonics) was "explained" by a spurious tiny
#: second fault on another blade
DENSE_KINDS = NONLINEAR_KINDS + ("track_split",)
DENSE_FACTORS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0)
#: the torsion crack, whose detection studies reach deeper than 2 x the default (under the
#: noisy sensors it is found at about 0.3-0.7 of GJ lost), is mapped at DEEP_FACTOR x too
#: (0.75 lost): a crack's compliance grows as 1 / (1 - lost), so its signature bends away
#: from the path's last segment, and with the path ending at 0.5 a torsion crack of 0.70
#: under noise was named a stiffness defect at probability 1.00. The compound crack is not:
#: mapped to 0.75 its path reaches the default stiffness defect's signature (one local
#: compliance), and off the grid nodes the interpolated atlas then named that defect a
#: compound crack at 1.00
DEEP_KINDS = ("torsion_crack",)
DEEP_FACTOR = 3.0


def map_magnitudes(kind: str, factors=MAGNITUDE_FACTORS) -> np.ndarray:
    """Magnitudes at which ``kind`` is solved, ``(M,)`` in the kind's unit.

    ``factors`` x the default magnitude (and :data:`DENSE_FACTORS` for the kinds of
    :data:`DENSE_KINDS`, :data:`DEEP_FACTOR` for those of :data:`DEEP_KINDS`); one beyond
    the kind's range is pulled back to the
    middle of [default, range end] (a crack losing 99 % of its stiffness is far outside
    the near-linear range of the others); sorted, unique, no zero.
    """
    k = FAULT_KINDS[kind]
    lo, hi = k.magnitude_range
    d = k.default_magnitude
    if kind in DENSE_KINDS:
        factors = tuple(sorted(set(factors) | set(DENSE_FACTORS)))
    if kind in DEEP_KINDS:
        factors = tuple(sorted(set(factors) | {DEEP_FACTOR}))
    raw = [f * d if lo <= f * d <= hi else 0.5 * (d + (hi if f * d > hi else lo))
           for f in factors]
    m = np.unique(np.round(raw, 12))
    return m[m > 0.0]


def map_locations(kind: str, locations: Sequence[float] | None = MAP_LOCATIONS) -> tuple:
    """Locations x/R at which ``kind`` is solved: ``(None,)`` for an unlocated kind; else
    ``locations`` and the kind's default location, ascending and unique (None: the
    default location only). ``ValueError`` for a location outside
    :data:`rotor_sim.faults.LOCATION_RANGE`."""
    default = FAULT_KINDS[kind].default_location
    if default is None:
        return (None,)
    lo, hi = LOCATION_RANGE
    locs = sorted({round(float(x), 6) for x in (locations or ())} | {default})
    bad = [x for x in locs if not (np.isfinite(x) and lo <= x <= hi)]
    if bad:
        raise ValueError(f"map locations {bad} outside x/R [{lo}, {hi}]")
    return tuple(locs)


def checked_flight(advance_ratio: float, ct_sigma: float) -> FlightCondition:
    """The flight condition ``(mu, C_T/sigma)``; ``ValueError`` outside the envelope."""
    f = FlightCondition(float(advance_ratio), float(ct_sigma))
    f.validate()
    return f


# -- the cases of a build ---------------------------------------------------------------
@dataclass(frozen=True)
class MapCase:
    """One independent solve of a map build (small and picklable: it travels to a worker).

    ``kind`` None is the undamaged rotor; otherwise the fault ``kind`` at ``magnitude`` (its
    unit; at ``location`` x/R for a located kind, None: its default) on its default blades,
    re-trimmed at the same flight condition (mu, C_T/sigma).
    """

    advance_ratio: float
    thrust_coefficient_over_solidity: float
    kind: str | None = None
    magnitude: float = 0.0
    n_harmonics: int = N_HARMONICS
    location: float | None = None

    @property
    def condition(self) -> tuple:
        return (self.advance_ratio, self.thrust_coefficient_over_solidity)

    @property
    def entry(self) -> str:
        """The map entry id the case belongs to (:func:`~rotor_hums.maps.feature_map.entry_id`)."""
        if self.kind is None:
            return "baseline"
        default = FAULT_KINDS[self.kind].default_location if self.kind in FAULT_KINDS \
            else None
        loc = self.location if self.location is not None else default
        return entry_id(self.kind, loc)

    @property
    def label(self) -> str:
        """``"baseline"`` or ``"<entry id>=<magnitude>"`` (``"torsion_crack@0.80=0.25"``)."""
        return "baseline" if self.kind is None else f"{self.entry}={self.magnitude:g}"


@dataclass(frozen=True)
class CaseResult:
    """What a worker sends back for a :class:`MapCase`.

    ``phasors`` ``(C, H)`` complex own-azimuth phasors of the solution (None when the case
    failed, ``error`` then says why); ``solve_time_s`` wall and ``cpu_s`` process CPU
    seconds of the solve (the undamaged trim a worker solves first is not included).
    """

    case: MapCase
    phasors: np.ndarray | None
    error: str = ""
    solve_time_s: float = 0.0
    cpu_s: float = 0.0


def map_cases(advance_ratio: float = DEFAULT_ADVANCE_RATIO,
              thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA,
              factors=MAGNITUDE_FACTORS, kinds=None,
              n_harmonics: int = N_HARMONICS,
              locations: Sequence[float] | None = MAP_LOCATIONS) -> list[MapCase]:
    """The cases of a map: the undamaged rotor first, then every kind (default: all of
    :data:`rotor_sim.faults.FAULT_KINDS`, in that order) at each of its
    :func:`map_locations` (located kinds) and :func:`map_magnitudes`."""
    mu, ct = float(advance_ratio), float(thrust_coefficient_over_solidity)
    checked_flight(mu, ct)                      # refuse a bad condition before any work
    cases = [MapCase(mu, ct, None, 0.0, n_harmonics)]
    kinds = tuple(kinds or FAULT_KINDS)
    unknown = [k for k in kinds if k not in FAULT_KINDS]
    if unknown:
        raise ValueError(f"unknown fault kinds {unknown}; valid kinds: {', '.join(FAULT_KINDS)}")
    for kind in kinds:
        for loc in map_locations(kind, locations):
            cases += [MapCase(mu, ct, kind, float(m), n_harmonics, loc)
                      for m in map_magnitudes(kind, factors)]
    return cases


@functools.lru_cache(maxsize=4)     # an atlas build's worker may alternate conditions
def baseline_solution(advance_ratio: float,
                      thrust_coefficient_over_solidity: float) -> RotorSolution:
    """The undamaged trim at a flight condition, solved once per process (the cases of a
    build, and of the next build at the same condition, warm-start from it)."""
    return solve_rotor(flight=checked_flight(advance_ratio, thrust_coefficient_over_solidity))


def solve_case(case: MapCase) -> CaseResult:
    """Solve one case (the function an executor maps; top level, so it pickles by name).

    Never raises for a solve that fails or does not converge: the result carries the
    reason and the build leaves the magnitude out.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        base = baseline_solution(case.advance_ratio, case.thrust_coefficient_over_solidity)
        if not base.converged:
            return CaseResult(case, None, "baseline trim did not converge")
        t0, c0 = time.perf_counter(), time.process_time()
        if case.kind is None:
            sol = base
        else:
            k = FAULT_KINDS[case.kind]
            spec = FaultSpec(case.kind, k.default_blades, case.magnitude, case.location)
            sol = solve_with_faults([spec], flight=base.flight, baseline=base)
            if not sol.converged:
                return CaseResult(case, None, "trim did not converge",
                                  time.perf_counter() - t0, time.process_time() - c0)
        z = solution_phasors(sol, DEFAULT_LAYOUT, case.n_harmonics)
    except Exception as exc:                          # noqa: BLE001 - keep the other cases
        return CaseResult(case, None, repr(exc), time.perf_counter() - t0,
                          time.process_time() - c0)
    return CaseResult(case, z, "", time.perf_counter() - t0, time.process_time() - c0)

