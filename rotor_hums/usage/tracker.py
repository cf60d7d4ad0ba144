"""Usage of one rotor from its streams, ROS-free: :class:`UsageTracker` and its status.

The HUMS core (:class:`rotor_hums.core.HumsCore`) hands the tracker what it takes in: each
batch of ``/rotor/flight_condition`` messages (one per revolution: stamp, mu, C_T/sigma,
rotor speed) to the regime recogniser (:class:`~rotor_hums.usage.regimes.RegimeRecognizer`),
each batch of ``/rotor/blade_loads`` samples to the structural usage
(:class:`~rotor_hums.usage.fatigue.UsageMonitor`), booked to the regime recognised last.
Both are incremental (the rainflow residue and the recogniser's short windows are all they
keep), so memory stays flat over a long flight.

Bad input is a data-quality count, never a crash: a flight-condition message that is not
finite or has no positive rotor speed is skipped (``flight_messages_skipped``), a load
sample with a non-finite channel is skipped whole (``load_samples_skipped``: a gap in the
rainflow history joins the samples on either side, as a dropped sample does).

:func:`usage_report` is the ``<node>: usage`` status; its keys are written here only
(:func:`usage_key`, :data:`USAGE_SUMMARY_KEYS`), read back by :func:`usage_from_status`.
"""
from __future__ import annotations

import math

import numpy as np

from rotor_sim import wire
from rotor_sim.status import ERROR, OK, WARN, StatusReport, value_pairs

from .fatigue import HOUR_S, UNATTRIBUTED, UsageMonitor
from .regimes import REGIME_NAMES, RegimeRecognizer

__all__ = ["USAGE_SUMMARY_KEYS", "UsageTracker", "usage_from_status", "usage_key",
           "usage_report"]

#: per-joint quantities of the usage status (key ``<quantity>.<joint>``): damage fraction
#: (Miner sum, life used at 1), damage per flight hour, exceedances of the limit load
JOINT_QUANTITIES = ("damage", "damage_per_hour", "exceedances")
#: the status's summary keys, in order
USAGE_SUMMARY_KEYS = ("regime", "flight_time_s", "flight_hours", "revolutions",
                      "damage_max", "exceedances_total", "flight_messages_skipped",
                      "load_samples_skipped")


def usage_key(quantity: str, name: str) -> str:
    """Key of a per-joint (``damage.blade_2/pitch_link``) or per-regime
    (``time_s.hover``) value of the usage status."""
    return f"{quantity}.{name}"


class UsageTracker:
    """Regimes and structural usage of one rotor, fed batch by batch.

    Parameters
    ----------
    n_blades : int
        Blades of the rotor.
    components : dict, optional
        Channel -> :class:`~rotor_hums.usage.fatigue.Component` (default: the installed
        ``config/usage/fatigue.yaml``).
    """

    def __init__(self, n_blades: int = 4, components: dict | None = None):
        self.regimes = RegimeRecognizer()
        self.monitor = UsageMonitor(n_blades, components)
        self.flight_messages_skipped = 0
        self.load_samples_skipped = 0
        self._last_load_ns: int | None = None
        self._columns: dict = {}

    @property
    def regime(self) -> str:
        """The regime recognised last (:data:`~rotor_hums.usage.fatigue.UNATTRIBUTED`
        before the first flight-condition message)."""
        return self.regimes.regime or UNATTRIBUTED

    def add_flight_conditions(self, stamps_ns, advance_ratio, ct_sigma, omega_rad_s) -> None:
        """Flight-condition messages in arrival order, ``(M,)`` each (ns, -, -, rad/s)."""
        rows = zip(np.asarray(stamps_ns, dtype=np.int64).ravel(),
                   np.asarray(advance_ratio, dtype=float).ravel(),
                   np.asarray(ct_sigma, dtype=float).ravel(),
                   np.asarray(omega_rad_s, dtype=float).ravel())
        for st, mu, ct, w in rows:
            if not (math.isfinite(mu) and math.isfinite(ct) and math.isfinite(w) and w > 0.0):
                self.flight_messages_skipped += 1
                continue
            self.regimes.update(int(st) * 1e-9, float(mu), float(ct), float(w))

    def add_loads(self, stamps_ns, names, effort) -> None:
        """Load samples ``effort (n, len(names))`` at ``stamps_ns (n,)``; ``names`` the
        joint names of the columns (those of :func:`rotor_sim.wire.load_joint_names` are
        used, in their order; a missing one makes the batch unusable, counted)."""
        key = tuple(names)
        cols = self._columns.get(key)
        if cols is None:
            idx = {n: i for i, n in enumerate(key)}
            cols = [idx.get(n, -1) for n in self.monitor.names]
            self._columns[key] = cols
        st = np.asarray(stamps_ns, dtype=np.int64).ravel()
        if st.size == 0:
            return
        x = np.asarray(effort, dtype=float).reshape(st.size, -1)
        if min(cols) < 0:
            self.load_samples_skipped += int(st.size)
            return
        x = x[:, cols]
        good = np.all(np.isfinite(x), axis=1)
        if not good.all():
            self.load_samples_skipped += int((~good).sum())
            st, x = st[good], x[good]
            if st.size == 0:
                return
        front = int(st.max())
        last = self._last_load_ns if self._last_load_ns is not None else int(st.min())
        duration_s = max(front - last, 0) * 1e-9
        self._last_load_ns = max(front, last)
        self.monitor.update(x, duration_s, self.regime)

    def summary(self) -> dict:
        """Everything the status and the reports carry, as numbers and names: the
        summary keys (:data:`USAGE_SUMMARY_KEYS`), ``time_s`` and ``revolutions`` per
        regime, and per joint name the quantities of :data:`JOINT_QUANTITIES`."""
        rep = self.monitor.report()
        t = self.monitor.time_s
        joints = {n: {q: r[q] for q in JOINT_QUANTITIES} for n, r in rep.items()}
        return {
            "regime": self.regime, "flight_time_s": t, "flight_hours": t / HOUR_S,
            "revolutions": int(sum(self.regimes.revolutions.values())),
            "damage_max": max((j["damage"] for j in joints.values()), default=0.0),
            "exceedances_total": int(sum(j["exceedances"] for j in joints.values())),
            "flight_messages_skipped": self.flight_messages_skipped,
            "load_samples_skipped": self.load_samples_skipped,
            "time_s": dict(self.regimes.time_s),
            "regime_revolutions": dict(self.regimes.revolutions),
            "joints": joints,
        }


def usage_report(node_name: str, tracker: UsageTracker) -> StatusReport:
    """The ``<node name>: usage`` status: OK; WARN once a limit load was exceeded; ERROR
    once a component's damage reaches 1 (its life under the stated curve is used up).

    Values (plain numbers, :func:`rotor_sim.status.value_pairs`): the summary keys, then
    ``time_s.<regime>`` and ``revolutions.<regime>`` for every regime of the table, then
    per joint ``damage.<joint>``, ``damage_per_hour.<joint>`` (left out before any flight
    time), ``exceedances.<joint>``.
    """
    s = tracker.summary()
    pairs: list = [(k, s[k]) for k in USAGE_SUMMARY_KEYS]
    pairs += [(usage_key("time_s", r), s["time_s"][r]) for r in REGIME_NAMES]
    pairs += [(usage_key("revolutions", r), s["regime_revolutions"][r]) for r in REGIME_NAMES]
    for name, j in s["joints"].items():
        pairs += [(usage_key(q, name), j[q]) for q in JOINT_QUANTITIES]
    if s["damage_max"] >= 1.0:
        level, state = ERROR, "a component's fatigue life is used up"
    elif s["exceedances_total"]:
        level, state = WARN, f"{s['exceedances_total']} limit-load exceedance(s)"
    else:
        level, state = OK, "no exceedance"
    message = (f"regime {s['regime']}, {s['flight_hours']:.4f} flight h, max damage "
               f"{s['damage_max']:.3g}; {state}")
    return StatusReport(wire.status_name(node_name, wire.TASK_USAGE), level, message,
                        value_pairs(pairs), wire.HW_ROTOR)


def usage_from_status(values) -> dict:
    """The numbers of a usage status's ``(key, value)`` pairs back: the summary keys
    (floats, ``regime`` a name), ``time_s`` / ``revolutions`` by regime and the per-joint
    quantities ``{joint: {quantity: float}}``."""
    kv = dict(values)
    out: dict = {k: (kv[k] if k == "regime" else float(kv[k]))
                 for k in USAGE_SUMMARY_KEYS if k in kv}
    out["time_s"] = {r: float(kv[usage_key("time_s", r)]) for r in REGIME_NAMES
                     if usage_key("time_s", r) in kv}
    joints: dict = {}
    for k, v in kv.items():
        q, _, name = k.partition(".")
        if q in JOINT_QUANTITIES and "/" in name:
            joints.setdefault(name, {})[q] = float(v)
    out["joints"] = joints
    return out
