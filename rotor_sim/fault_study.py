"""The rotor-system diagnostic study: baseline and every fault, re-trimmed, compared.

:func:`run_fault_study` solves the undamaged rotor and each fault of a list at one flight
condition (each fault re-trimmed: the pilot flies the damaged aircraft) and returns a
:class:`FaultStudy` holding, per fault, the :class:`~rotor_sim.change_classes.HarmonicChange`
of the damaged blade's tip response, the hub forces and moments and the damaged blade's
component loads. :mod:`rotor_sim.reports.tables` turns it into the paper's Tables 3-5.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from .api import BLADE_CHANNELS, HUB_CHANNELS, RotorSolution, solve_rotor, solve_with_faults
from .baseline import baseline_blade
from .blade import StiffnessChange
from .change_classes import HarmonicChange, harmonic_change, thresholds_si
from .faults import CRACK_LENGTH_OVER_R, FAULT_KINDS, FaultSpec
from .rotor_model import ModelOptions
from .structure import BladeStructure
from .trim import FlightCondition

TIP_CHANNELS = ("tip_lag", "tip_flap", "tip_twist")     # the paper's v, w, phi order
NONLINEAR_KINDS = ("freeplay_pitch_control", "freeplay_lag_damper", "friction_lag_hinge",
                   "friction_flap_hinge", "friction_pitch_control")


@dataclass
class FaultCase:
    """One fault's solution and its changes against the baseline."""

    spec: FaultSpec                  # resolved (defaults filled in)
    solution: RotorSolution
    changes: dict                    # channel -> HarmonicChange (damaged blade / hub)
    solve_time_s: float

    @property
    def damaged_blade(self) -> int:
        return self.spec.blades[0]

    @property
    def label(self) -> str:
        return self.spec.kind


@dataclass
class FaultStudy:
    flight: FlightCondition
    options: ModelOptions
    baseline: RotorSolution
    cases: list = field(default_factory=list)
    total_time_s: float = 0.0
    methods: dict = field(default_factory=dict)      # kind -> periodic-solution method


def changes_for(baseline: RotorSolution, damaged: RotorSolution, blade: int) -> dict:
    """:class:`HarmonicChange` of every channel: blade channels of ``blade``, hub channels."""
    out = {ch: harmonic_change(baseline, damaged, ch, blade) for ch in BLADE_CHANNELS}
    out.update({ch: harmonic_change(baseline, damaged, ch) for ch in HUB_CHANNELS})
    return out


def run_fault_study(specs=None, flight: FlightCondition = FlightCondition(),
                    options: ModelOptions = ModelOptions(), nonlinear_method="harmonic_balance",
                    progress=None) -> FaultStudy:
    """Solve the baseline and each fault of ``specs`` (default: all twelve at paper values).

    ``nonlinear_method``: periodic-solution method for the freeplay and friction kinds
    (``'harmonic_balance'``, verified against time marching in the tests, or
    ``'time_marching'``, 0.5-2 s CPU each). ``progress(i, n, text)`` is called before each solve.
    """
    t0 = time.perf_counter()
    specs = [FaultSpec(k) for k in FAULT_KINDS] if specs is None else list(specs)
    n = len(specs) + 1
    if progress:
        progress(0, n, "baseline")
    base = solve_rotor(flight=flight, options=options)
    if not base.converged:
        raise RuntimeError(f"baseline trim did not converge at {flight}")
    study = FaultStudy(flight, options, base)
    for i, spec in enumerate(specs, start=1):
        spec = spec.resolved()
        method = nonlinear_method if spec.kind in NONLINEAR_KINDS else "harmonic_balance"
        if progress:
            progress(i, n, spec.kind)
        t1 = time.perf_counter()
        sol = solve_with_faults([spec], flight, options, baseline=base, method=method)
        if not sol.converged:
            raise RuntimeError(f"{spec.kind}: re-trim did not converge")
        study.cases.append(FaultCase(spec, sol, changes_for(base, sol, spec.blades[0]),
                                     time.perf_counter() - t1))
        study.methods[spec.kind] = method
    study.total_time_s = time.perf_counter() - t0
    return study


def change_norm(changes: dict, channels=TIP_CHANNELS + HUB_CHANNELS) -> float:
    """Size of a change: RMS over channels and harmonics 0-8 of the phasor differences,
    each normalised by its Table 2 'moderate' threshold (dimensionless)."""
    vals = [changes[ch].delta_complex_mag / thresholds_si(changes[ch].kind)[0] for ch in channels]
    return float(np.sqrt(np.mean(np.square(np.concatenate(vals)))))


__all__ = ["FaultCase", "FaultStudy", "HarmonicChange", "NONLINEAR_KINDS", "TIP_CHANNELS",
           "change_norm", "changes_for", "run_fault_study"]


def crack_frequency_trend(damages, location_over_r: float = 0.3, n_elements: int = 20,
                          root: str = "cantilever", blade=None):
    """The paper's Fig. 2: non-rotating first flap, lag and torsion frequencies of a blade
    with a 1 %-long crack (EI_flap, EI_lag and GJ each reduced by the damage ``D``) at
    ``location_over_r``, normalised by the undamaged blade's.

    ``root='cantilever'`` (default) clamps the root as in a non-rotating shake test of the
    spar; ``'articulated'`` keeps the hinges (then the rigid flap/lag modes are skipped).
    Returns ``(damages (n,), ratios (n, 3))`` in the order flap, lag, torsion.
    """
    blade = blade or baseline_blade()
    R = blade.radius_m
    lo = (location_over_r - 0.5 * CRACK_LENGTH_OVER_R) * R
    hi = lo + CRACK_LENGTH_OVER_R * R

    def first_three(b):
        st = BladeStructure(b, 0.0, n_elements, root=root)
        w, vec = st.eigen()
        kinds, _ = st.classify(vec)
        out = {}
        for wi, k in zip(w, kinds):
            if wi > 1e-3 * (2 * np.pi) and k not in out:     # skip rigid (0 Hz) modes
                out[k] = wi
        return np.array([out["flap"], out["lag"], out["torsion"]])

    # the undamaged reference uses the same (refined) mesh: factor-1 segment
    ref = first_three(dataclasses.replace(
        blade, stiffness_changes=(StiffnessChange(lo, hi, 1.0, 1.0, 1.0),)))
    ratios = []
    for d in np.asarray(damages, dtype=float):
        f = 1.0 - d
        crack = StiffnessChange(lo, hi, f, f, f, "crack")
        b = dataclasses.replace(blade, stiffness_changes=(crack,))
        ratios.append(first_three(b) / ref)
    return np.asarray(damages, dtype=float), np.array(ratios)
