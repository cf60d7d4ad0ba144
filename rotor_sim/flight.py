"""The flight condition and its bounds (no numpy, no ROS: light enough for every caller).

:class:`FlightCondition` is what :class:`rotor_sim.trim.Trim` trims to; its defaults and
ranges here are the only ones: the sim's and the HUMS's node parameters
(:mod:`rotor_sim.sim_params`, :mod:`rotor_hums.params`), the feature map, the CLIs and the
docs tables take them from this module (``rotor_sim.trim`` re-exports them).
"""
from __future__ import annotations

from dataclasses import dataclass

#: the paper's flight condition: advance ratio mu = 0.3 ...
DEFAULT_ADVANCE_RATIO = 0.3
#: ... at the weight coefficient C_T/sigma = 0.0726 (sets the air density:
#: :func:`rotor_sim.trim.density_for`)
DEFAULT_CT_SIGMA = 0.0726
#: advance ratios the trim covers: hover to mu = 0.4 (the paper's forward-flight range; the
#: Drees inflow and the quasi-steady aerodynamics are not meant for faster flight)
ADVANCE_RATIO_RANGE = (0.0, 0.4)
#: C_T/sigma accepted: what trims, healthy and with every fault kind at its magnitude range
#: ends, over the whole ADVANCE_RATIO_RANGE (measured with rotor_sim.api.solve_with_faults;
#: the trim fails below ~0.02 at mu 0.3-0.4, and faulted rotors near 0.02). 0.05 = air 1.45x
#: denser than at the default 0.0726, already beyond a cold sea-level day; 0.15 = about twice
CT_SIGMA_RANGE = (0.05, 0.15)


@dataclass(frozen=True)
class FlightCondition:
    """Steady level flight: advance ratio (flight speed / tip speed) and weight C_T/sigma,
    within :data:`ADVANCE_RATIO_RANGE` and :data:`CT_SIGMA_RANGE` (:meth:`validate`)."""

    advance_ratio: float = DEFAULT_ADVANCE_RATIO
    thrust_coefficient_over_solidity: float = DEFAULT_CT_SIGMA

    def validate(self):
        """``ValueError`` naming the value and its range when outside the bounds above."""
        lo, hi = ADVANCE_RATIO_RANGE
        if not (lo <= self.advance_ratio <= hi):
            raise ValueError(f"advance_ratio must be within [{lo:g}, {hi:g}], "
                             f"got {self.advance_ratio}")
        lo, hi = CT_SIGMA_RANGE
        if not (lo <= self.thrust_coefficient_over_solidity <= hi):
            raise ValueError(f"thrust_coefficient_over_solidity must be within [{lo:g}, {hi:g}] "
                             "(where every fault kind trims), "
                             f"got {self.thrust_coefficient_over_solidity}")
