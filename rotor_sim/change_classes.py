"""Change classes (the paper's Table 2): harmonic changes against the undamaged rotor, graded.

The paper's Table 2 grades a change as negligible (``~``), moderate (``○``) or
significant (``●``):

============  ================  =============  ===========  ============  ===========
class          tip flap/lag      tip torsion    hub force    hub moment    phase
============  ================  =============  ===========  ============  ===========
negligible     < 0.25 in         < 0.25 deg     < 170 lb     < 2500 lb-in  < 10 deg
moderate       0.25 - 0.50 in    0.25 - 0.50    170 - 340    2500 - 5000   10 - 30
significant    > 0.50 in         > 0.50 deg     > 340 lb     > 5000 lb-in  > 30 deg
============  ================  =============  ===========  ============  ===========

A table cell lists every harmonic whose change is moderate or significant, e.g.
``1-●+ 2-○−`` (1/rev rises significantly, 2/rev falls moderately), or ``~``.

Definitions used here (the paper does not spell them out):

* magnitude change of harmonic n: ``|A_n|(damaged) − |A_n|(baseline)``; for n = 0 the
  signed steady values are differenced, so ``0-●−`` means the mean moved down;
* phase change: the wrapped difference of the phases, graded only where the harmonic is
  *present* in both solutions, i.e. both magnitudes are at least
  :data:`PHASE_PRESENCE_FRACTION` of the negligible magnitude threshold (the phase of a
  component that is not there is noise); otherwise the phase class is "n/a" (−1).

Everything is SI inside; thresholds are converted from the paper's units once.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import units
from .api import CHANNEL_KIND

#: Table 2 magnitude thresholds (moderate from, significant above) in the paper's units
THRESHOLDS_PAPER = {"length": (0.25, 0.50), "angle": (0.25, 0.50),
                    "force": (170.0, 340.0), "moment": (2500.0, 5000.0)}
#: Table 2 phase thresholds (deg)
PHASE_THRESHOLDS_DEG = (10.0, 30.0)
#: a phase is graded only if the harmonic's magnitude reaches this fraction of the
#: negligible threshold in both solutions (our choice; the paper is silent)
PHASE_PRESENCE_FRACTION = 0.5

NEGLIGIBLE, MODERATE, SIGNIFICANT, NOT_APPLICABLE = 0, 1, 2, -1
CLASS_NAMES = {NEGLIGIBLE: "negligible", MODERATE: "moderate", SIGNIFICANT: "significant",
               NOT_APPLICABLE: "n/a"}
SYMBOLS = {NEGLIGIBLE: "~", MODERATE: "○", SIGNIFICANT: "●"}


def thresholds_si(kind: str) -> tuple[float, float]:
    """Table 2 magnitude thresholds of a physical kind (length/angle/force/moment) in SI."""
    if kind not in THRESHOLDS_PAPER:
        raise KeyError(f"no Table 2 threshold for kind {kind!r}; "
                       f"valid: {', '.join(THRESHOLDS_PAPER)}")
    lo, hi = THRESHOLDS_PAPER[kind]
    f = units.TO_PAPER[kind]
    return lo / f, hi / f


def classify(value, thresholds) -> np.ndarray:
    """Class of ``|value|`` against ``(moderate, significant)`` thresholds (int array).

    Boundaries as Table 2 reads: below the first is negligible, above the second
    significant, the closed interval between moderate.
    """
    a = np.abs(np.asarray(value, dtype=float))
    lo, hi = thresholds
    return np.where(a < lo, NEGLIGIBLE, np.where(a > hi, SIGNIFICANT, MODERATE)).astype(int)


def wrap_deg(angle_deg):
    """Angle wrapped to (−180, 180]."""
    a = np.mod(np.asarray(angle_deg, dtype=float) + 180.0, 360.0) - 180.0
    return np.where(a == -180.0, 180.0, a)


@dataclass
class HarmonicChange:
    """Change of one channel's harmonics 0..n between baseline and damaged rotor (SI).

    Arrays have shape ``(n_harmonics,)``; phases in rad, phase change in deg.
    """

    channel: str
    kind: str
    base_mag: np.ndarray
    base_phase: np.ndarray
    dmg_mag: np.ndarray
    dmg_phase: np.ndarray

    @property
    def base_signed(self):
        """Harmonic magnitudes with the steady part signed."""
        s = self.base_mag.copy()
        s[0] *= np.cos(self.base_phase[0])
        return s

    @property
    def dmg_signed(self):
        s = self.dmg_mag.copy()
        s[0] *= np.cos(self.dmg_phase[0])
        return s

    @property
    def delta_mag(self) -> np.ndarray:
        """Signed magnitude change (steady part: change of the signed mean)."""
        return self.dmg_signed - self.base_signed

    @property
    def delta_complex_mag(self) -> np.ndarray:
        """Magnitude of the complex (phasor) difference, a phase-aware size of the change."""
        zb = self.base_mag * np.exp(-1j * self.base_phase)
        zd = self.dmg_mag * np.exp(-1j * self.dmg_phase)
        out = np.abs(zd - zb)
        out[0] = abs(self.delta_mag[0])
        return out

    @property
    def delta_phase_deg(self) -> np.ndarray:
        d = wrap_deg(np.rad2deg(self.dmg_phase - self.base_phase))
        d[0] = 0.0
        return d

    @property
    def magnitude_class(self) -> np.ndarray:
        return classify(self.delta_mag, thresholds_si(self.kind))

    @property
    def phase_present(self) -> np.ndarray:
        floor = PHASE_PRESENCE_FRACTION * thresholds_si(self.kind)[0]
        present = (self.base_mag >= floor) & (self.dmg_mag >= floor)
        present[0] = False       # the steady part has no phase
        return present

    @property
    def phase_class(self) -> np.ndarray:
        c = classify(self.delta_phase_deg, PHASE_THRESHOLDS_DEG)
        return np.where(self.phase_present, c, NOT_APPLICABLE)

    def cell(self, what: str = "magnitude") -> str:
        """Table cell in the paper's notation, e.g. ``'1-●+ 4-○−'`` or ``'~'``."""
        if what == "magnitude":
            cls, sign = self.magnitude_class, np.sign(self.delta_mag)
        elif what == "phase":
            cls, sign = self.phase_class, np.sign(self.delta_phase_deg)
        else:
            raise ValueError(f"what must be 'magnitude' or 'phase', not {what!r}")
        parts = [f"{n}-{SYMBOLS[int(c)]}{'+' if s >= 0 else '−'}"
                 for n, (c, s) in enumerate(zip(cls, sign)) if c in (MODERATE, SIGNIFICANT)]
        return " ".join(parts) if parts else "~"


def harmonic_change(baseline, damaged, channel: str, blade: int | None = None,
                    n_max: int = 8) -> HarmonicChange:
    """:class:`HarmonicChange` of ``channel`` between two :class:`~rotor_sim.api.RotorSolution`.

    ``blade`` (1-based) selects a blade channel; hub channels take ``None``.
    """
    bm, bp = baseline.harmonics(channel, n_max)
    dm, dp = damaged.harmonics(channel, n_max)
    if bm.ndim == 2:
        if blade is None:
            raise ValueError(f"{channel} is a blade channel: give blade=1..{bm.shape[0]}")
        bm, bp, dm, dp = bm[blade - 1], bp[blade - 1], dm[blade - 1], dp[blade - 1]
    elif blade is not None:
        raise ValueError(f"{channel} is a hub channel: blade must be None")
    return HarmonicChange(channel, CHANNEL_KIND[channel], bm, bp, dm, dp)
