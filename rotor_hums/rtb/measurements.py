"""Rotor track and balance (RTB) data model: adjustments, measurements, influence coefficients.

Pure numpy, independent of the physics: the influence coefficients are an input here (the
physics computes them in :mod:`rotor_hums.rtb.influence`). Units follow fielded RTB
practice, stated in every name: 1/rev vibration in in/s (``_ips``), track height and
lead/lag in inches (``_in``), adjustments in the unit of their :class:`AdjustmentType`.

Shapes: ``R`` regimes, ``V`` vibration channels
(:data:`rotor_hums.rtb.sensors.VIBRATION_CHANNELS`: vertical A+B, roll A-B), ``B`` blades
(array index ``b`` = blade ``b + 1``), ``T`` adjustment types, ``N = T * B`` adjustment
variables ordered type-major (``n = t * B + b``), ``M = 2 V + 2 B`` real measurement rows
per regime, stacked as
``[Re v (V), Im v (V), track (B), lead/lag (B)]``.

Track and lead/lag are per blade *relative to the blade mean* (a fielded tracker measures the
spread; the mean is not adjustable by a track-and-balance adjustment). The constructors centre
them, and centre the coefficients' measured-blade axis the same way, so an equal change on
all blades (the collective gauge) moves neither.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .sensors import VIBRATION_CHANNELS

__all__ = ["VIBRATION_LIMIT_IPS", "TRACK_SPLIT_LIMIT_IN", "LEAD_LAG_WEIGHT_PER_IN",
           "ADJUSTMENT_WEIGHT_PER_LIMIT",
           "DEFAULT_RELATIVE_UNCERTAINTY", "AdjustmentType", "Measurements",
           "InfluenceCoefficients", "Weights", "within_limits", "passes_limits", "track_split_in"]

#: 1/rev vibration acceptance limit per channel and regime, in/s: the product's RTB
#: requirement ("typically about 0.2 in/s vibration before a solution is offered"), the
#: order of the fielded RTB acceptance levels; a vibration phasor passes when its magnitude
#: is at most this.
VIBRATION_LIMIT_IPS = 0.2
#: blade track split acceptance limit (highest minus lowest blade tip height) per regime, in:
#: the product's RTB requirement ("0.25 in track split").
TRACK_SPLIT_LIMIT_IN = 0.25
#: default least-squares weight of lead/lag per inch (assumption, no fielded source here:
#: half the track weight, since lead/lag has no acceptance limit in that requirement but a lead/lag
#: spread is still worth reducing).
LEAD_LAG_WEIGHT_PER_IN = 0.5 / TRACK_SPLIT_LIMIT_IN
#: default cost of the adjustments in the least squares: a move of one whole per-blade limit
#: of a type (its gauge-free part, see :class:`InfluenceCoefficients`) weighs as much as this
#: fraction of an acceptance limit (assumption: small enough to change nothing a limit can
#: measure -- 0.005 of a limit per pitch-link step against the 2 limits of track one step
#: moves -- yet it keeps the solver off directions that buy almost nothing for large moves,
#: e.g. balance weights on opposite blades, whose 1/rev forces cancel)
ADJUSTMENT_WEIGHT_PER_LIMIT = 0.1
#: default relative (1-sigma) uncertainty of every influence coefficient, used for the
#: solution's confidence when none is given. 0.02: calibrated on the model rotor's own Monte
#: Carlo (24 random mistracks and imbalances, one adjustment flight, 79 % flown within the
#: limits): 0.02 scores best (Brier 0.19; mean confidence 0.59, so still conservative),
#: against 0.21 at 0.01, 0.26 at 0.03 and 0.44 at 0.05; at 0.2 (coefficients of another tail
#: number) every solution that cancels a few ips reads 0.00 although it works (measured
#: 2026-12-22). For another aircraft than the model, pass a larger ``relative_uncertainty``
#: to :class:`InfluenceCoefficients` (fielded systems refine their coefficients for this).
DEFAULT_RELATIVE_UNCERTAINTY = 0.02


def _finite(name: str, a: np.ndarray) -> None:
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has non-finite values")


@dataclass(frozen=True)
class AdjustmentType:
    """One kind of discrete RTB adjustment, the same on every blade.

    Parameters
    ----------
    name : str
        e.g. ``'pitch_link'``, ``'trim_tab'``, ``'balance_weight'``.
    unit : str
        physical unit of one unit of adjustment, e.g. ``'flat'`` (turnbuckle flats), ``'deg'``
        (tab bend), ``'lb'`` (balance mass).
    step : float
        the discrete step in ``unit`` (> 0): adjustments are integer multiples of it.
    max_steps : int
        per-blade limit, in steps (>= 0): ``|steps| <= max_steps``.
    radius_m : float or None
        radius of a balance weight, m (None for pitch links and tabs); descriptive only, the
        coefficients already contain its effect.
    """

    name: str
    unit: str
    step: float
    max_steps: int
    radius_m: float | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.step) and self.step > 0):
            raise ValueError(f"adjustment {self.name!r}: step must be finite and > 0, "
                             f"got {self.step}")
        if int(self.max_steps) != self.max_steps or self.max_steps < 0:
            raise ValueError(f"adjustment {self.name!r}: max_steps must be an integer >= 0, "
                             f"got {self.max_steps}")


@dataclass(frozen=True)
class Measurements:
    """RTB measurements of all regimes.

    Parameters
    ----------
    regimes : tuple of str
        regime names, length ``R`` (e.g. ``('ground', 'hover', 'mu_0.2')``).
    vibration_ips : ndarray, complex, (R, V)
        1/rev vibration phasors, in/s.
    track_in : ndarray, (R, B)
        blade tip height per blade, in (centred on the blade mean on construction).
    lead_lag_in : ndarray, (R, B)
        blade lead/lag per blade, in (centred on construction).
    vibration_channels : tuple of str
        names of the ``V`` vibration channels.

    Use :meth:`from_regimes` to stack the per-regime triples of
    :func:`rotor_hums.rtb.sensors.regime_measurement`.
    """

    regimes: tuple[str, ...]
    vibration_ips: np.ndarray
    track_in: np.ndarray
    lead_lag_in: np.ndarray
    vibration_channels: tuple[str, ...] = VIBRATION_CHANNELS

    def __post_init__(self) -> None:
        v = np.atleast_2d(np.asarray(self.vibration_ips, dtype=complex))
        t = np.atleast_2d(np.asarray(self.track_in, dtype=float))
        ll = np.atleast_2d(np.asarray(self.lead_lag_in, dtype=float))
        r = len(self.regimes)
        if v.shape != (r, len(self.vibration_channels)):
            raise ValueError(f"vibration_ips shape {v.shape} != (regimes {r}, vibration "
                             f"channels {len(self.vibration_channels)})")
        if t.ndim != 2 or t.shape[0] != r or t.shape[1] < 2:
            raise ValueError(f"track_in shape {t.shape} != (regimes {r}, blades >= 2)")
        if ll.shape != t.shape:
            raise ValueError(f"lead_lag_in shape {ll.shape} != track_in shape {t.shape}")
        for name, a in (("vibration_ips", v), ("track_in", t), ("lead_lag_in", ll)):
            _finite(name, a)
        object.__setattr__(self, "regimes", tuple(self.regimes))
        object.__setattr__(self, "vibration_ips", v)
        object.__setattr__(self, "track_in", t - t.mean(axis=1, keepdims=True))
        object.__setattr__(self, "lead_lag_in", ll - ll.mean(axis=1, keepdims=True))

    @classmethod
    def from_regimes(cls, regimes, triples,
                     vibration_channels: tuple[str, ...] = VIBRATION_CHANNELS) -> Measurements:
        """Stack per-regime ``(vibration_ips (V,), track_in (B,), lead_lag_in (B,))`` triples
        (as :func:`rotor_hums.rtb.sensors.regime_measurement` returns them).

        Parameters
        ----------
        regimes : sequence of str or of objects with a ``name``
            the ``R`` regimes (names, or :class:`rotor_hums.rtb.regimes.Regime`).
        triples : sequence of tuple
            one triple per regime, in the same order.
        vibration_channels : tuple of str
            names of the ``V`` vibration channels.
        """
        names = tuple(getattr(r, "name", r) for r in regimes)
        triples = list(triples)
        if len(triples) != len(names):
            raise ValueError(f"{len(triples)} measurement triples for {len(names)} regimes")
        if not names:
            raise ValueError("no regimes")
        v, t, ll = (np.stack([np.asarray(tr[i]) for tr in triples]) for i in range(3))
        return cls(names, v, t, ll, tuple(vibration_channels))

    @property
    def n_blades(self) -> int:
        """Number of blades ``B``."""
        return int(self.track_in.shape[1])

    def stacked(self) -> np.ndarray:
        """Real rows ``(R, M)``: ``[Re v, Im v, track, lead/lag]`` per regime."""
        v = self.vibration_ips
        return np.concatenate([v.real, v.imag, self.track_in, self.lead_lag_in], axis=1)

    def with_stacked(self, rows: np.ndarray) -> Measurements:
        """The same layout with the values of real rows ``(R, M)`` (as :meth:`stacked`)."""
        nv = len(self.vibration_channels)
        nb = self.n_blades
        return Measurements(self.regimes, rows[:, :nv] + 1j * rows[:, nv:2 * nv],
                            rows[:, 2 * nv:2 * nv + nb], rows[:, 2 * nv + nb:],
                            self.vibration_channels)


@dataclass(frozen=True)
class InfluenceCoefficients:
    """Change of every measurement per unit of every (adjustment type, blade), per regime.

    Parameters
    ----------
    adjustments : tuple of AdjustmentType
        the ``T`` adjustment types (their order is the ``T`` axis).
    regimes : tuple of str
        the ``R`` regimes (must match the measurements').
    vibration_ips_per_unit : ndarray, complex, (R, V, T, B)
        1/rev vibration phasor change per unit adjustment, in/s per unit.
    track_in_per_unit : ndarray, (R, B, T, B)
        track change of measured blade (axis 1) per unit adjustment of (type, blade), in per
        unit; centred over axis 1 on construction (track relative to the blade mean).

    On construction every coefficient is also centred over the adjusted-blade axis (the last):
    the *collective gauge*, an equal adjustment of every blade, leaves the blades alike (the
    re-trim takes it up) and so moves no 1/rev vibration and no relative track or lead/lag;
    the solver relies on it (:mod:`rotor_hums.rtb.solver`).
    lead_lag_in_per_unit : ndarray, (R, B, T, B)
        lead/lag change, as ``track_in_per_unit``.
    vibration_channels : tuple of str
        names of the ``V`` vibration channels.
    relative_uncertainty : float
        1-sigma relative uncertainty of each coefficient (for the solution's confidence).
    covariance : ndarray (N, N) or None
        the recursive-least-squares covariance of :func:`~rotor_hums.rtb.solver.update_coefficients`
        (in 1/unit^2, ``N = T * B`` type-major); None before any update.
    """

    adjustments: tuple[AdjustmentType, ...]
    regimes: tuple[str, ...]
    vibration_ips_per_unit: np.ndarray
    track_in_per_unit: np.ndarray
    lead_lag_in_per_unit: np.ndarray
    vibration_channels: tuple[str, ...] = VIBRATION_CHANNELS
    relative_uncertainty: float = DEFAULT_RELATIVE_UNCERTAINTY
    covariance: np.ndarray | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        v = np.asarray(self.vibration_ips_per_unit, dtype=complex)
        t = np.asarray(self.track_in_per_unit, dtype=float)
        ll = np.asarray(self.lead_lag_in_per_unit, dtype=float)
        r, nt, nv = len(self.regimes), len(self.adjustments), len(self.vibration_channels)
        if nt == 0:
            raise ValueError("influence coefficients need at least one adjustment type")
        if t.ndim != 4 or t.shape[0] != r or t.shape[2] != nt or t.shape[1] != t.shape[3]:
            raise ValueError(f"track_in_per_unit shape {t.shape} != (regimes {r}, blades, "
                             f"adjustment types {nt}, blades)")
        nb = t.shape[1]
        if v.shape != (r, nv, nt, nb):
            raise ValueError(f"vibration_ips_per_unit shape {v.shape} != {(r, nv, nt, nb)}")
        if ll.shape != t.shape:
            raise ValueError(f"lead_lag_in_per_unit shape {ll.shape} != {t.shape}")
        for name, a in (("vibration_ips_per_unit", v), ("track_in_per_unit", t),
                        ("lead_lag_in_per_unit", ll)):
            _finite(name, a)
        if not (np.isfinite(self.relative_uncertainty) and self.relative_uncertainty >= 0):
            raise ValueError(f"relative_uncertainty must be >= 0, got "
                             f"{self.relative_uncertainty}")
        if self.covariance is not None:
            p = np.asarray(self.covariance, dtype=float)
            if p.shape != (nt * nb, nt * nb):
                raise ValueError(f"covariance shape {p.shape} != {(nt * nb, nt * nb)}")
            object.__setattr__(self, "covariance", p)
        object.__setattr__(self, "adjustments", tuple(self.adjustments))
        object.__setattr__(self, "regimes", tuple(self.regimes))
        # the collective gauge: an equal adjustment of every blade leaves every blade alike
        # (the re-trim takes it up), so it moves neither the 1/rev vibration nor the track or
        # lead/lag relative to the mean -- removed exactly over the adjusted-blade axis 3
        v = v - v.mean(axis=3, keepdims=True)
        t = t - t.mean(axis=1, keepdims=True)
        t = t - t.mean(axis=3, keepdims=True)
        ll = ll - ll.mean(axis=1, keepdims=True)
        ll = ll - ll.mean(axis=3, keepdims=True)
        object.__setattr__(self, "vibration_ips_per_unit", v)
        object.__setattr__(self, "track_in_per_unit", t)
        object.__setattr__(self, "lead_lag_in_per_unit", ll)

    @property
    def n_blades(self) -> int:
        """Number of blades ``B``."""
        return int(self.track_in_per_unit.shape[1])

    @property
    def steps(self) -> np.ndarray:
        """Step of every adjustment type ``(T,)`` in its unit."""
        return np.array([a.step for a in self.adjustments])

    def stacked(self) -> np.ndarray:
        """Real matrix ``(R, M, N)`` per unit adjustment, rows as :meth:`Measurements.stacked`."""
        r, nv = self.vibration_ips_per_unit.shape[:2]
        n = len(self.adjustments) * self.n_blades
        v = self.vibration_ips_per_unit.reshape(r, nv, n)
        t = self.track_in_per_unit.reshape(r, self.n_blades, n)
        ll = self.lead_lag_in_per_unit.reshape(r, self.n_blades, n)
        return np.concatenate([v.real, v.imag, t, ll], axis=1)

    def with_stacked(self, mats: np.ndarray, covariance: np.ndarray | None) -> \
            InfluenceCoefficients:
        """The same layout with the values of ``mats`` ``(R, M, N)`` (as :meth:`stacked`)."""
        r, nv = self.vibration_ips_per_unit.shape[:2]
        nt, nb = len(self.adjustments), self.n_blades
        v = (mats[:, :nv] + 1j * mats[:, nv:2 * nv]).reshape(r, nv, nt, nb)
        t = mats[:, 2 * nv:2 * nv + nb].reshape(r, nb, nt, nb)
        ll = mats[:, 2 * nv + nb:].reshape(r, nb, nt, nb)
        return InfluenceCoefficients(self.adjustments, self.regimes, v, t, ll,
                                     self.vibration_channels, self.relative_uncertainty,
                                     covariance)

    def check_matches(self, measured: Measurements) -> None:
        """Raise ValueError unless ``measured`` has this layout (regimes, channels, blades)."""
        if measured.regimes != self.regimes:
            raise ValueError(f"measurement regimes {measured.regimes} != coefficient regimes "
                             f"{self.regimes}")
        if measured.vibration_channels != self.vibration_channels:
            raise ValueError(f"measurement vibration channels {measured.vibration_channels} "
                             f"!= coefficient channels {self.vibration_channels}")
        if measured.n_blades != self.n_blades:
            raise ValueError(f"measurements have {measured.n_blades} blades, coefficients "
                             f"{self.n_blades}")


@dataclass(frozen=True)
class Weights:
    """Least-squares weights per unit of each measurement kind (1/in/s, 1/in).

    The defaults make every residual dimensionless in units of its acceptance limit, so the
    weighted residual norm reads "in acceptance limits". ``regime`` ``(R,)`` scales whole
    regimes (None: all 1). ``adjustment_per_limit``: the cost of the adjustments themselves
    (:data:`ADJUSTMENT_WEIGHT_PER_LIMIT`), per whole per-blade limit of a type.
    """

    vibration_per_ips: float = 1.0 / VIBRATION_LIMIT_IPS
    track_per_in: float = 1.0 / TRACK_SPLIT_LIMIT_IN
    lead_lag_per_in: float = LEAD_LAG_WEIGHT_PER_IN
    regime: tuple[float, ...] | None = None
    adjustment_per_limit: float = ADJUSTMENT_WEIGHT_PER_LIMIT

    def __post_init__(self) -> None:
        if not (np.isfinite(self.adjustment_per_limit) and self.adjustment_per_limit >= 0):
            raise ValueError(f"adjustment_per_limit must be finite and >= 0, got "
                             f"{self.adjustment_per_limit}")

    def rows(self, n_regimes: int, n_vibration: int, n_blades: int) -> np.ndarray:
        """Weights of the stacked real rows ``(R, M)`` (see :meth:`Measurements.stacked`)."""
        per = np.concatenate([np.full(2 * n_vibration, self.vibration_per_ips),
                              np.full(n_blades, self.track_per_in),
                              np.full(n_blades, self.lead_lag_per_in)])
        reg = np.ones(n_regimes) if self.regime is None else np.asarray(self.regime, float)
        if reg.shape != (n_regimes,):
            raise ValueError(f"regime weights shape {reg.shape} != ({n_regimes},)")
        w = reg[:, None] * per[None, :]
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError("weights must be finite and >= 0")
        return w


def track_split_in(track_in: np.ndarray) -> np.ndarray:
    """Track split (highest minus lowest blade), in, over the last (blade) axis."""
    t = np.asarray(track_in, dtype=float)
    return t.max(axis=-1) - t.min(axis=-1)


def passes_limits(vibration_ips: np.ndarray, track_in: np.ndarray,
                  vibration_limit_ips: float = VIBRATION_LIMIT_IPS,
                  track_split_limit_in: float = TRACK_SPLIT_LIMIT_IN) -> np.ndarray:
    """Acceptance of each regime from the arrays ``vibration_ips (..., V)`` and
    ``track_in (..., B)``: bool ``(...)``, as :func:`within_limits`."""
    vib_ok = np.all(np.abs(vibration_ips) <= vibration_limit_ips, axis=-1)
    return vib_ok & (track_split_in(track_in) <= track_split_limit_in)


def within_limits(values: Measurements, vibration_limit_ips: float = VIBRATION_LIMIT_IPS,
                  track_split_limit_in: float = TRACK_SPLIT_LIMIT_IN) -> np.ndarray:
    """Whether each regime meets the acceptance limits, ``(R,)`` bool.

    A regime passes when every 1/rev vibration phasor magnitude is at most
    ``vibration_limit_ips`` and the track split is at most ``track_split_limit_in`` (lead/lag
    has no acceptance limit). ``within_limits(m).all()`` is the whole-aircraft verdict.
    """
    return passes_limits(values.vibration_ips, values.track_in, vibration_limit_ips,
                         track_split_limit_in)
