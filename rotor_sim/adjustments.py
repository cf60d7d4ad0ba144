"""Rotor track-and-balance (RTB) adjustments as blade edits: pitch link, trim tab, weight.

The three adjustments a fielded RTB system (the Army's AVA, TM 1-6625-724-13&P) asks a
maintainer to make, per blade, as changes of a :class:`~rotor_sim.blade.BladeDefinition`:

* ``pitch_link`` -- turnbuckle of the pitch link turned by ``amount`` flats (a longer link
  raises the blade's pitch): ``pitch_offset_rad += amount * FLAT_LENGTH_M / pitch_horn_arm_m``
  (:func:`deg_per_flat` for the baseline 0.254 m horn). Exactly the pitch offset of the
  ``track_split`` fault, so ``n`` flats are a split of ``n * DEG_PER_FLAT`` degrees.
* ``trim_tab`` -- trailing-edge tab over :data:`TRIM_TAB_SPAN_OVER_R`, chord fraction
  :data:`TRIM_TAB_CHORD_FRACTION`, bent ``amount`` degrees *trailing edge up* (positive:
  the fielded "tab up" that makes the blade climb): a
  :class:`~rotor_sim.blade.TrimTab`, whose section loads are thin-airfoil flap theory
  (:func:`rotor_sim.aerodynamics.flap_effectiveness`): a quarter-chord moment change
  ``dCm = -dCm/ddelta * amount`` (nose up for tab up) *and* the camber's lift change
  ``dCl = -dCl/ddelta * amount`` over the tab span.
* ``balance_weight`` -- ``amount`` lb added to the blade's spindle at
  :data:`BALANCE_WEIGHT_RADIUS_M`, on the pitch axis (:data:`BALANCE_WEIGHT_CHORD_OFFSET_M`
  = 0): a :class:`~rotor_sim.blade.PointMass` (negative: weight removed from the as-built
  spindle weights, which the baseline blade mass already contains). A point mass is a
  lumped station, not a mesh node: the mesh does not change.

Zero amounts leave a blade exactly as it was (the same object: no new mesh, modes or
airloads). Adjustments combine with faults (:func:`rotor_sim.api.solve_with_faults`
applies the faults, then the adjustments).

Fielded steps and limits (:class:`AdjustmentKind`: ``step``, ``max_steps`` per blade, and
the wider ``amount_range`` the sim accepts) are stated with their sources at each kind.
"""
from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from . import units
from .baseline import RotorDefinition, config_dir, load_config
from .blade import BladeDefinition, PointMass, TrimTab

__all__ = ["ADJUSTMENT_KINDS", "BALANCE_WEIGHT_CHORD_OFFSET_M", "BALANCE_WEIGHT_LABEL",
           "BALANCE_WEIGHT_RADIUS_M", "FLAT_LENGTH_M", "TRIM_TAB_CHORD_FRACTION",
           "TRIM_TAB_LABEL", "TRIM_TAB_SPAN_OVER_R", "Adjustment", "AdjustmentKind",
           "apply_adjustments", "deg_per_flat", "per_blade_totals", "scaled"]

# ------------------------------------------------------------------------ pitch link
#: pitch-link length change per flat (m). No public UH-60 figure was found. Assumed: the
#: length is set by one 3/4-16 UNJF threaded rod end (lead 1/16 in) turned in a hex fitting,
#: one flat = 1/6 turn: (1/16 in) / 6 = 1/96 in = 0.265 mm -> 0.060 deg per flat.
#: Why one thread and not a two-thread (differential) turnbuckle, which would double it: the
#: Army AVA procedure (TM 1-6625-724-13&P, 0071 00) finishes a ground track with half-flat
#: moves and expects "two sets of ground adjustments" to bring the track spread below
#: 0.25 in, so half a flat must move a blade's track by less than that limit. This model's
#: ground track sensitivity is 6.7 in per degree of blade pitch (rotor_hums.rtb.influence,
#: docs/rtb.md): half a flat moves track 0.20 in with this figure, and 0.40 in with the
#: differential turnbuckle, which would leave a track that half-flat moves cannot finish.
FLAT_LENGTH_M = (1.0 / 16.0) / 6.0 * units.IN_M


def deg_per_flat() -> float:
    """Blade pitch per flat of the baseline blade (deg): :data:`FLAT_LENGTH_M` over the
    pitch-horn arm (``chosen.pitch_horn_arm_m`` of the ``sh60_rotor.yaml`` that
    :func:`rotor_sim.baseline.config_dir` finds now, 0.254 m in the shipped one) -> 0.060
    deg per flat. A blade with another arm gets FLAT_LENGTH_M / its own arm.

    Read on use (a ``$SH60_ROTOR_CONFIG`` set later is honoured), cached per file; the
    module attribute ``DEG_PER_FLAT`` is this value.
    """
    return _deg_per_flat_of(str(config_dir() / "sh60_rotor.yaml"))


@functools.cache
def _deg_per_flat_of(path: str) -> float:
    return float(np.rad2deg(FLAT_LENGTH_M / float(load_config(path)["chosen"]["pitch_horn_arm_m"])))


def __getattr__(name: str):
    # DEG_PER_FLAT depends on the configuration: computed when asked for, not at import
    if name == "DEG_PER_FLAT":
        return deg_per_flat()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# ------------------------------------------------------------------------ trim tab
#: tab span (x/R). The UH-60A blade's trim tab is quoted at about 0.73-0.86 R (as given in
#: the project brief; not verified against a public drawing).
TRIM_TAB_SPAN_OVER_R = (0.73, 0.86)
#: tab chord over the blade chord: assumed 0.10 (about 2 in of the 20.76 in chord; no public
#: UH-60 figure found). Thin-airfoil theory then gives dCl/ddelta = 2.49 /rad and
#: dCm_c/4/ddelta = -0.54 /rad (:func:`rotor_sim.aerodynamics.flap_effectiveness`). Thin-
#: airfoil theory overstates a small tab's effectiveness (the trailing-edge boundary layer
#: weakens it): an upper bound of the real tab's moment and lift.
TRIM_TAB_CHORD_FRACTION = 0.10
TRIM_TAB_LABEL = "rtb trim tab"

# ------------------------------------------------------------------------ balance weight
#: radius of the balance weights (m). The UH-60's main-rotor balance weights are bolted to
#: brackets on the blade spindle ("maximum weight allowed on one spindle is 5 pounds",
#: TM 1-6625-724-13&P, 0069 00, UH-60 ground balance), between the elastomeric bearing's
#: focal point (the 15 in hinge offset) and the blade cuff. Their radius is not public:
#: taken as 20 in (5 in outboard of the hinge). The weight flaps and lags with the blade.
BALANCE_WEIGHT_RADIUS_M = 20.0 * units.IN_M
#: chordwise position of the weights: on the pitch axis (the brackets are above and below
#: the spindle, symmetric about the chord plane; their vertical offset is not modelled)
BALANCE_WEIGHT_CHORD_OFFSET_M = 0.0
BALANCE_WEIGHT_LABEL = "rtb spindle balance weight"


@dataclass(frozen=True)
class AdjustmentKind:
    """One kind of RTB adjustment.

    ``step``: the fielded discrete step (in ``unit``); ``max_steps``: the per-blade limit
    of a solution, in steps (``|amount| <= step * max_steps``); ``amount_range``: the
    inclusive range of a blade's total amount the physics and the sim parameters accept
    (wider than a solution's limit: faults may need more); ``source``: where step and limit
    come from.
    """

    name: str
    description: str
    unit: str
    step: float
    max_steps: int
    amount_range: tuple
    source: str

    @property
    def limit(self) -> float:
        """The per-blade limit of a solution, ``step * max_steps`` (``unit``)."""
        return self.step * self.max_steps


ADJUSTMENT_KINDS = {k.name: k for k in (
    AdjustmentKind(
        "pitch_link", "pitch-link turnbuckle turned (positive: link longer, pitch up)",
        "flat", 0.5, 40, (-50.0, 50.0),
        "step: the AVA's half-flat moves (TM 1-6625-724-13&P, 0071 00: 'no more than 1/2 "
        "flat pitch link moves'); limit 20 flats (1.2 deg, chosen: twice the paper's "
        "0.635 deg track split); range +-50 flats (+-2.98 deg, the "
        "track_split fault's +-3 deg)"),
    AdjustmentKind(
        "trim_tab", "trailing-edge trim tab bent (positive: trailing edge up, blade climbs)",
        "deg", 0.5, 10, (-15.0, 15.0),
        "step: the AVA specifies tab bends in 1/2 degree increments; limit +-5 deg ('total "
        "blade trim tab bends are not to exceed +-5 degrees in any pocket'); range: the "
        "largest fielded limit in the same manual, +-15 deg (TM 1-6625-724-13&P, 0071 00 "
        "and 0073 00)"),
    AdjustmentKind(
        "balance_weight", "weight added to the blade spindle (negative: removed)",
        "lb", 0.0625, 80, (-5.0, 5.0),
        "step: one balance washer, about 1 oz (70106-08105-102); limit and range: 'maximum "
        "weight allowed on one spindle is 5 pounds' (TM 1-6625-724-13&P, 0069 00, UH-60)"),
)}


@dataclass(frozen=True)
class Adjustment:
    """One adjustment of one blade: ``kind`` (a key of :data:`ADJUSTMENT_KINDS`), ``blade``
    (1-based, as a maintainer counts them), ``amount`` in the kind's unit."""

    kind: str
    blade: int
    amount: float

    def resolved(self, n_blades: int | None = None) -> Adjustment:
        """The adjustment checked: a known kind, an integer blade (within 1..``n_blades``
        when given), a finite amount within the kind's ``amount_range``.

        Raises
        ------
        ValueError
            Naming the valid kinds, blades or range.
        """
        if self.kind not in ADJUSTMENT_KINDS:
            raise ValueError(f"unknown adjustment kind {self.kind!r}; valid kinds: "
                             + ", ".join(ADJUSTMENT_KINDS))
        k = ADJUSTMENT_KINDS[self.kind]
        b = self.blade
        if isinstance(b, (bool, np.bool_)) or not isinstance(b, (int, np.integer)) or b < 1 \
                or (n_blades is not None and b > n_blades):
            upper = f"..{n_blades}" if n_blades is not None else " or more"
            raise ValueError(f"{self.kind}: blade must be an integer 1{upper}, got {b!r}")
        try:
            amount = float(self.amount)
        except (TypeError, ValueError):
            amount = float("nan")
        lo, hi = k.amount_range
        if not (np.isfinite(amount) and lo <= amount <= hi):
            raise ValueError(f"{self.kind}.amount must be within [{lo:g}, {hi:g}] {k.unit} "
                             f"per blade, got {self.amount!r}")
        return Adjustment(self.kind, int(b), amount)


def per_blade_totals(adjustments: Iterable[Adjustment], n_blades: int) -> dict:
    """``{kind: ndarray (n_blades,)}`` of the summed amounts of (resolved) adjustments,
    every kind present (zeros where none); the total of each blade is checked against the
    kind's ``amount_range`` as well."""
    out = {name: np.zeros(n_blades) for name in ADJUSTMENT_KINDS}
    for a in adjustments:
        r = a.resolved(n_blades)
        out[r.kind][r.blade - 1] += r.amount
    for name, tot in out.items():
        lo, hi = ADJUSTMENT_KINDS[name].amount_range
        for b, v in enumerate(tot):
            if not lo <= v <= hi:
                raise ValueError(f"{name}: blade {b + 1} totals {v:g} "
                                 f"{ADJUSTMENT_KINDS[name].unit}, outside [{lo:g}, {hi:g}]")
    return out


def _adjust_blade(blade: BladeDefinition, flats: float, tab_deg: float,
                  weight_lb: float) -> BladeDefinition:
    rep = dataclasses.replace
    if flats != 0.0:
        blade = rep(blade, pitch_offset_rad=blade.pitch_offset_rad
                    + flats * FLAT_LENGTH_M / blade.pitch_horn_arm_m)
    if tab_deg != 0.0:
        R = blade.radius_m
        old = next((t for t in blade.trim_tabs if t.label == TRIM_TAB_LABEL), None)
        others = tuple(t for t in blade.trim_tabs if t is not old)
        defl = np.deg2rad(tab_deg) + (old.deflection_rad if old is not None else 0.0)
        tab = TrimTab(TRIM_TAB_SPAN_OVER_R[0] * R, TRIM_TAB_SPAN_OVER_R[1] * R,
                      TRIM_TAB_CHORD_FRACTION, float(defl), TRIM_TAB_LABEL)
        blade = rep(blade, trim_tabs=others + (tab,))
    if weight_lb != 0.0:
        r = BALANCE_WEIGHT_RADIUS_M
        if not blade.hinge_offset_m <= r <= blade.radius_m:
            raise ValueError(f"balance weight radius {r} m is off the blade "
                             f"[{blade.hinge_offset_m}, {blade.radius_m}] m")
        pm = PointMass(r, weight_lb * units.LB_KG, BALANCE_WEIGHT_CHORD_OFFSET_M,
                       BALANCE_WEIGHT_LABEL)
        blade = rep(blade, point_masses=blade.point_masses + (pm,))
    return blade


def apply_adjustments(rotor: RotorDefinition, adjustments: Iterable[Adjustment]
                      ) -> RotorDefinition:
    """A rotor with the RTB ``adjustments`` applied to its blades.

    Amounts of the same kind on the same blade add up (each blade's total checked against
    the kind's ``amount_range``). A blade whose totals are all zero is the same object as
    before, and with no adjustment at all the rotor itself is returned.

    Parameters
    ----------
    rotor : RotorDefinition
        The rotor (possibly faulted: faults and adjustments combine).
    adjustments : iterable of Adjustment
        The adjustments (validated here, :meth:`Adjustment.resolved`).

    Returns
    -------
    RotorDefinition

    Raises
    ------
    ValueError
        An unknown kind, a blade outside 1..number of blades, an amount or a blade's total
        outside the kind's range.
    """
    adjustments = list(adjustments)
    if not adjustments:
        return rotor
    nb = rotor.number_of_blades
    tot = per_blade_totals(adjustments, nb)
    blades = list(rotor.blades)
    changed = False
    for i in range(nb):
        flats = float(tot["pitch_link"][i])
        tab = float(tot["trim_tab"][i])
        weight = float(tot["balance_weight"][i])
        if flats or tab or weight:
            blades[i] = _adjust_blade(blades[i], flats, tab, weight)
            changed = True
    return rotor.with_blades(blades) if changed else rotor


def scaled(adjustments: Iterable[Adjustment], fraction: float) -> list:
    """The adjustments with every amount times ``fraction`` (the magnitude continuation of
    :func:`rotor_sim.api.solve_with_faults` scales them with the faults)."""
    return [dataclasses.replace(a, amount=float(a.amount) * fraction) for a in adjustments]
