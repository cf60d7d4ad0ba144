"""Table 2 classes of every harmonic change, vectorised over channels and harmonics.

Same definitions as :class:`rotor_sim.change_classes.HarmonicChange` (its thresholds, phase
thresholds, phase-presence rule, symbols are reused, not restated):

* magnitude change ``|z_n|(now) - |z_n|(baseline)``; the steady part by the signed means;
* phase change, wrapped to (-180, 180] deg, graded only where the harmonic is present in
  both (``>= PHASE_PRESENCE_FRACTION`` x the negligible magnitude bound), else n/a (-1);
* component loads (not in Table 2) take the thresholds of their physical kind
  (``rotor_sim.api.CHANNEL_KIND``: pitch-link and lag-damper forces as the hub forces,
  170/340 lb; the 15 % R flap bending moment as the hub moments, 2500/5000 lb-in).

Shapes: ``C`` channels (:class:`~rotor_hums.channels.ChannelLayout`), ``H`` harmonics.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotor_sim.change_classes import (
    CLASS_NAMES,
    MODERATE,
    NEGLIGIBLE,
    NOT_APPLICABLE,
    PHASE_PRESENCE_FRACTION,
    PHASE_THRESHOLDS_DEG,
    SIGNIFICANT,
    SYMBOLS,
    classify,
    wrap_deg,
)

from .channels import DEFAULT_LAYOUT, ChannelLayout

__all__ = ["ChangeClasses", "classify_changes", "classify_levels", "cell", "worst",
           "NEGLIGIBLE", "MODERATE", "SIGNIFICANT", "NOT_APPLICABLE", "CLASS_NAMES", "SYMBOLS"]


def _signed(z):
    m = np.abs(z)
    m[..., 0] = np.real(z[..., 0])
    return m


@dataclass
class ChangeClasses:
    """Changes of ``current`` against ``baseline`` phasors with their Table 2 classes.

    ``delta_mag`` ``(C, H)`` signed magnitude change (SI), ``delta_phase_deg`` ``(C, H)``,
    ``magnitude_class`` / ``phase_class`` ``(C, H)`` int (-1 = n/a, also where a
    channel has no data), ``delta_complex`` ``(C, H)`` phasor difference.
    """

    delta_mag: np.ndarray
    delta_phase_deg: np.ndarray
    magnitude_class: np.ndarray
    phase_class: np.ndarray
    delta_complex: np.ndarray
    layout: ChannelLayout = DEFAULT_LAYOUT

    def cell(self, channel: int, what: str = "magnitude") -> str:
        """Paper notation for one column, e.g. ``'1-●+ 2-○−'`` or ``'~'``."""
        if what == "magnitude":
            return cell(self.magnitude_class[channel], self.delta_mag[channel])
        if what == "phase":
            return cell(self.phase_class[channel], self.delta_phase_deg[channel])
        raise ValueError(f"what must be 'magnitude' or 'phase', not {what!r}")

    def worst(self, channels) -> int:
        """Worst magnitude or phase class over the given columns."""
        ch = np.asarray(channels)
        return worst(np.concatenate((self.magnitude_class[ch].ravel(),
                                     self.phase_class[ch].ravel())))


def classify_changes(baseline, current, layout: ChannelLayout = DEFAULT_LAYOUT) -> ChangeClasses:
    """Table 2 classes of ``current (C, H)`` against ``baseline (C, H)`` phasors (SI)."""
    zb = np.asarray(baseline)
    zc = np.asarray(current)
    th = layout.thresholds                                  # (C, 2)
    dmag = _signed(zc) - _signed(zb)
    with np.errstate(invalid="ignore"):
        dph = wrap_deg(np.rad2deg(np.angle(zb) - np.angle(zc)))   # phase = -arg z
    dph[:, 0] = 0.0
    lo, hi = th[:, :1], th[:, 1:]
    a = np.abs(dmag)
    mclass = np.where(a < lo, NEGLIGIBLE, np.where(a > hi, SIGNIFICANT, MODERATE))
    floor = PHASE_PRESENCE_FRACTION * th[:, :1]
    present = (np.abs(zb) >= floor) & (np.abs(zc) >= floor)
    present[:, 0] = False
    pclass = np.where(present, classify(np.nan_to_num(dph), PHASE_THRESHOLDS_DEG), NOT_APPLICABLE)
    missing = ~(np.isfinite(zb) & np.isfinite(zc))
    mclass = np.where(missing, NOT_APPLICABLE, mclass).astype(int)
    pclass = np.where(missing, NOT_APPLICABLE, pclass).astype(int)
    return ChangeClasses(dmag, dph, mclass, pclass, zc - zb, layout)


def classify_levels(values, kind_thresholds) -> np.ndarray:
    """Table 2 class of absolute levels (e.g. the 1/rev hub load of a rotor out of balance)."""
    return classify(values, kind_thresholds)


def cell(classes, signed_values) -> str:
    """``'n-<symbol><sign>'`` for every moderate/significant harmonic, or ``'~'``."""
    parts = [f"{n}-{SYMBOLS[int(c)]}{'+' if s >= 0 else '−'}"
             for n, (c, s) in enumerate(zip(classes, signed_values))
             if c in (MODERATE, SIGNIFICANT)]
    return " ".join(parts) if parts else "~"


def worst(classes) -> int:
    """Largest class present (negligible if none is applicable)."""
    c = np.asarray(classes)
    c = c[c >= 0]
    return int(c.max()) if c.size else NEGLIGIBLE
