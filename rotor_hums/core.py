"""``HumsCore``: samples in; per-revolution harmonics, averaged changes, classes, verdict out.

ROS-free; the node (:mod:`rotor_hums.ros.hums_node`), the offline bag evaluator and the
benchmark drive it the same way::

    core = HumsCore(HumsConfig(baseline="learn"), feature_map=fm)
    # per message (cheap: one row copied into a preallocated buffer)
    core.add_tip_state(stamp_ns, names, position, velocity)   # JointState arrays
    core.add_loads(stamp_ns, names, effort)
    core.add_hub(stamp_ns, fx, fy, fz, mx, my, mz)
    # now and then (node: a 20 Hz timer; offline: at the end with final=True)
    batch = core.process()           # fitted revolutions (FitResult) of this call
    verdict = core.evaluate()        # Verdict: state, level, message, isolation, classes
    reports = core.reports()         # StatusReport list for /diagnostics (ROS-free)

or, with samples already joined (``stamp_ns (M,)``, ``azimuth (M,)`` blade-1 azimuth
wrapped to [0, 2 pi), ``values (M, C)`` in :class:`~rotor_hums.channels.ChannelLayout`
order): ``core.feed(stamp_ns, azimuth, values, omega)``.

Levels are ints (0 OK, 1 WARN, 2 ERROR, 3 STALE), as diagnostic_msgs defines them.
Level rule of the verdict: OK healthy; WARN a change is detected (the verdict names it);
ERROR when a Table 2 *significant* magnitude change is present, or the monitor cannot work.
"""
from __future__ import annotations

import array
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from rotor_sim import units

from .averaging import PhasorWindow
from .baseline import Baseline
from .channels import (AZIMUTH_JOINT, DEFAULT_LAYOUT, LOAD_CHANNELS, TIP_CHANNELS,
                       ChannelLayout)
from .harmonic_fit import FitResult, FitSettings, RevolutionFitter
from .isolation import Isolation, IsolationSettings, Isolator, detect_changes
from .stream import RevolutionSegmenter, SampleBuffer, StreamJoiner
from .thresholds import (MODERATE, NEGLIGIBLE, SIGNIFICANT, ChangeClasses, classify_changes,
                         classify_levels, worst)

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}
NAME_PREFIX = "rotor_hums: "


@dataclass
class HumsConfig:
    """Settings of the monitor (the node's parameters of the same names)."""

    average_revs: int = 8
    baseline: str = "learn"              # 'learn' | 'model' | path to a baseline file
    learn_revs: int = 16
    advance_ratio: float = 0.3
    thrust_coefficient_over_solidity: float = 0.0726
    baseline_save_path: str = ""         # where to write a learned baseline ('' = nowhere)
    n_blades: int = 4
    fit: FitSettings = field(default_factory=FitSettings)
    isolation: IsolationSettings = field(default_factory=IsolationSettings)
    buffer_capacity: int = 1 << 16       # rows per stream between two process() calls


@dataclass
class StatusReport:
    """One DiagnosticStatus worth of content, ROS-free: values are strings."""

    name: str
    level: int
    message: str
    values: list = field(default_factory=list)      # [(key, str)]
    hardware_id: str = "main_rotor"


@dataclass
class Verdict:
    """The monitor's current conclusion (see the module docstring for the level rule)."""

    state: str          # waiting | learning | averaging | healthy | fault | poor_match | no_map
    level: int
    message: str
    isolation: Isolation | None = None
    classes: ChangeClasses | None = None
    delta: np.ndarray | None = None       # (C, H) complex
    sigma: np.ndarray | None = None       # (C, H)
    mean: np.ndarray | None = None        # (C, H) complex, averaged window
    stamp_ns: int = 0


def pooled_sigma(se) -> np.ndarray:
    """Noise of phasor means ``(C, H)``: per entry, but never below the channel's pooled
    value (white noise gives harmonics 1..N equal complex variance and the steady term a
    quarter of it), which steadies a scatter estimated from a few revolutions."""
    se = np.nan_to_num(np.asarray(se, dtype=float), nan=0.0)
    if se.shape[1] < 2:
        return se
    pooled = np.sqrt(np.mean(se[:, 1:] ** 2, axis=1))
    floor = np.repeat(pooled[:, None], se.shape[1], axis=1)
    floor[:, 0] *= 0.5
    return np.maximum(se, floor)


class HumsCore:
    """The HUMS pipeline for one rotor (see the module docstring)."""

    def __init__(self, config: HumsConfig = HumsConfig(), feature_map=None,
                 baseline: Baseline | None = None):
        self.config = config
        self.layout = ChannelLayout(config.n_blades)
        L = self.layout
        self.tip_cols = np.concatenate([L.columns(c) for c in TIP_CHANNELS])
        self.load_cols = np.concatenate([L.columns(c) for c in LOAD_CHANNELS])
        self.hub_cols = L.hub_columns
        self._tip_joint_names = [L.names[c] for c in self.tip_cols]
        self._load_joint_names = [L.names[c] for c in self.load_cols]
        cap = config.buffer_capacity
        self.tach = SampleBuffer(2 + self.tip_cols.size, cap)
        self.loads = SampleBuffer(self.load_cols.size, cap)
        self.hub = SampleBuffer(self.hub_cols.size, cap)
        self.joiner = StreamJoiner(L.n_channels, (self.tip_cols, self.load_cols, self.hub_cols))
        self.segmenter = RevolutionSegmenter(L.n_channels, config.fit.max_gap_rad)
        self.fitter = RevolutionFitter(config.fit, L.azimuth_offset)
        H = config.fit.n_harmonics + 1
        self.window = PhasorWindow(config.average_revs, L.n_channels, H)
        self._learn: list = []
        self._learn_n = 0
        self.baseline: Baseline | None = None
        self.feature_map = None
        self.isolator: Isolator | None = None
        self.map_state = "none"               # none | building | ready | failed
        self.map_error = ""
        self._tip_names = None
        self._load_names = None
        self.revolutions = 0                  # fitted (at least one channel)
        self.skipped = {"samples": 0, "gap": 0, "nan": 0}
        self.channel_fits_dropped = 0
        self.last_stamp_ns = 0
        self._restarts_seen = 0
        self._rate_hist: deque = deque(maxlen=64)      # (stamp_ns, tach rows so far)
        self._tach_rows = 0
        self.last_batch: FitResult | None = None
        mode = config.baseline
        if baseline is not None:
            self.baseline = baseline
        elif mode not in ("learn", "model"):
            self.baseline = Baseline.load(mode, self.layout)
        if feature_map is not None:
            self.set_feature_map(feature_map)

    # -- configuration ------------------------------------------------------------------
    def set_feature_map(self, fm) -> None:
        """Install a feature map (and the model baseline if ``baseline='model'``)."""
        self.feature_map = fm
        self.isolator = Isolator(fm, self.config.isolation, self.layout)
        self.map_state = "ready"
        if self.config.baseline == "model" and self.baseline is None:
            self.baseline = Baseline(fm.baseline.copy(), np.zeros(fm.baseline.shape), 0,
                                     "model", self.layout.names, dict(fm.flight))

    def map_failed(self, reason: str) -> None:
        self.map_state, self.map_error = "failed", reason

    def reset_baseline(self) -> None:
        """Forget the baseline (and learn it again if the mode is 'learn')."""
        self._learn, self._learn_n = [], 0
        if self.config.baseline == "learn":
            self.baseline = None

    # -- ingestion (message callbacks: minimal work) ------------------------------------
    def _map_joints(self, names, wanted, with_azimuth):
        idx = {n: i for i, n in enumerate(names)}
        miss = len(names)                      # index of the NaN appended to the data
        take = [idx.get(n, miss) for n in wanted]
        if with_azimuth:
            take = [idx.get(AZIMUTH_JOINT, miss)] + take
        return list(names), np.array(take, dtype=np.intp), idx.get(AZIMUTH_JOINT, -1)

    @staticmethod
    def _as_array(x):
        if isinstance(x, array.array):
            return np.frombuffer(x, dtype=float) if x.typecode == "d" else np.asarray(x, float)
        return np.asarray(x, dtype=float)

    def add_tip_state(self, stamp_ns: int, names, position, velocity=()) -> None:
        """A ``/rotor/blade_tip_state`` JointState: tach azimuth and tip channels."""
        if names != self._tip_names:
            self._tip_names, self._tip_take, self._az_index = self._map_joints(
                names, self._tip_joint_names, True)
        buf = self.tach
        if buf.n >= buf.stamp.size:
            buf.overflow += 1
            return
        p = np.append(self._as_array(position), np.nan)
        row = buf.rows[buf.n]
        vals = p[self._tip_take]
        row[0] = vals[0]
        j = self._az_index
        row[1] = velocity[j] if 0 <= j < len(velocity) else np.nan
        row[2:] = vals[1:]
        buf.stamp[buf.n] = stamp_ns
        buf.n += 1
        buf.total += 1

    def add_loads(self, stamp_ns: int, names, effort) -> None:
        """A ``/rotor/blade_loads`` JointState (efforts)."""
        if names != self._load_names:
            self._load_names, self._load_take, _ = self._map_joints(
                names, self._load_joint_names, False)
        self.loads.append(stamp_ns, np.append(self._as_array(effort), np.nan)[self._load_take])

    def add_hub(self, stamp_ns: int, fx, fy, fz, mx, my, mz) -> None:
        """A ``/rotor/hub_wrench`` WrenchStamped (N, N m)."""
        self.hub.append(stamp_ns, (fx, fy, fz, mx, my, mz))

    # -- batch ingestion (raw subscriptions decoded by rotor_hums.cdr) --------------------
    def add_tip_states(self, stamp_ns, names, position, velocity=None) -> None:
        """Many ``/rotor/blade_tip_state`` messages with the same ``names``:
        ``stamp_ns (n,)``, ``position (n, m)``, ``velocity (n, m)`` or None."""
        names = list(names)
        if names != self._tip_names:
            self._tip_names, self._tip_take, self._az_index = self._map_joints(
                names, self._tip_joint_names, True)
        n = len(stamp_ns)
        p = np.concatenate((np.asarray(position, float), np.full((n, 1), np.nan)), axis=1)
        vals = p[:, self._tip_take]
        rows = np.empty((n, 2 + self.tip_cols.size))
        rows[:, 0] = vals[:, 0]
        j = self._az_index
        v = None if velocity is None else np.asarray(velocity, float)
        rows[:, 1] = v[:, j] if v is not None and 0 <= j < v.shape[1] else np.nan
        rows[:, 2:] = vals[:, 1:]
        self.tach.extend(np.asarray(stamp_ns, np.int64), rows)

    def add_loads_batch(self, stamp_ns, names, effort) -> None:
        """Many ``/rotor/blade_loads`` messages with the same ``names``."""
        names = list(names)
        if names != self._load_names:
            self._load_names, self._load_take, _ = self._map_joints(
                names, self._load_joint_names, False)
        n = len(stamp_ns)
        e = np.concatenate((np.asarray(effort, float), np.full((n, 1), np.nan)), axis=1)
        self.loads.extend(np.asarray(stamp_ns, np.int64), e[:, self._load_take])

    def add_hub_batch(self, stamp_ns, values) -> None:
        """Many ``/rotor/hub_wrench`` messages: ``values (n, 6)`` fx, fy, fz, mx, my, mz."""
        self.hub.extend(np.asarray(stamp_ns, np.int64), np.asarray(values, float))

    def add_serialized(self, tip=(), loads=(), hub=()) -> None:
        """Serialised (CDR) messages of the three topics, as raw subscriptions deliver."""
        from .cdr import decode_joint_states, decode_wrench_stampeds
        if tip:
            for st, names, pos, vel in decode_joint_states(tip, "position"):
                self.add_tip_states(st, names, pos, vel)
        if loads:
            for st, names, eff, _ in decode_joint_states(loads, "effort"):
                self.add_loads_batch(st, names, eff)
        if hub:
            self.add_hub_batch(*decode_wrench_stampeds(hub))

    # -- processing ---------------------------------------------------------------------
    def process(self, active=(True, True, True), final: bool = False) -> FitResult | None:
        """Join, segment and fit what the buffers hold; returns this call's revolutions."""
        tach = self.tach.drain()
        self._tach_rows += tach[0].size
        st, az, vals = self.joiner.join(tach, self.loads.drain(), self.hub.drain(),
                                        active, final)
        if self.joiner.restarts != self._restarts_seen:          # time jumped back
            self._restarts_seen = self.joiner.restarts
            self.segmenter.reset()
            self.window.reset()
        return self._consume(st, az, vals, final)

    def feed(self, stamp_ns, azimuth, values, omega=None, final: bool = False):
        """Joined samples (see the module docstring); returns the fitted revolutions."""
        t = np.asarray(stamp_ns, dtype=np.int64)
        o = np.argsort(t, kind="stable")
        t = t[o]
        keep = np.r_[True, t[1:] != t[:-1]]
        if self.joiner.front_ns is not None:
            keep &= t > self.joiner.front_ns
        t = t[keep]
        psi = np.asarray(azimuth, dtype=float)[o][keep]
        v = np.asarray(values, dtype=float)[o][keep]
        w = np.full(t.size, np.nan) if omega is None else \
            np.broadcast_to(np.asarray(omega, dtype=float), (o.size,))[o][keep]
        self._tach_rows += t.size
        if t.size == 0:
            return self._consume(t, psi, v, final)
        u = self.joiner._unwrap(t, psi, w)
        self.joiner.front_ns = int(t[-1])
        return self._consume(t, u, v, final)

    def _consume(self, stamps, az, values, final) -> FitResult | None:
        if stamps.size:
            self.last_stamp_ns = int(stamps[-1])
            self._rate_hist.append((self.last_stamp_ns, self._tach_rows))
        psi, v, off, rev, t = self.segmenter.push(stamps, az, values, final)
        if rev.size == 0:
            return None
        res = self.fitter.fit(psi, v, off, rev, t)
        for r in res.skip_reason:
            self.skipped[r] += 1
        self.channel_fits_dropped += res.channel_fits_dropped
        allnan = np.isnan(res.phasors).all(axis=(1, 2))
        if allnan.any():
            self.skipped["nan"] += int(allnan.sum())
            keep = ~allnan
            res = FitResult(res.phasors[keep], res.rev[keep], res.stamp_ns[keep],
                            res.n_samples[keep], res.skipped, res.skip_reason,
                            res.channel_fits_dropped, res.stamp_end_ns[keep])
        Z = res.phasors
        if Z.shape[0]:
            self.revolutions += Z.shape[0]
            if self.baseline is None and self.config.baseline == "learn":
                need = self.config.learn_revs - self._learn_n
                take = Z[:need]
                self._learn.append(take)
                self._learn_n += take.shape[0]
                if self._learn_n >= self.config.learn_revs:
                    self.baseline = Baseline.from_revolutions(
                        np.concatenate(self._learn), "learned", self.layout.names,
                        {"advance_ratio": self.config.advance_ratio,
                         "thrust_coefficient_over_solidity":
                             self.config.thrust_coefficient_over_solidity})
                    self._learn = []
                    if self.config.baseline_save_path:
                        self.baseline.save(self.config.baseline_save_path)
            self.window.push(Z, res.rev)
        self.last_batch = res
        return res

    # -- statistics ---------------------------------------------------------------------
    @property
    def sample_rate_hz(self) -> float:
        """Tach samples per second of stamp time over the recent past."""
        h = self._rate_hist
        if len(h) < 2:
            return float("nan")
        t1, n1 = h[-1]
        older = [e for e in h if t1 - e[0] >= 1e9]        # the newest entry >= 1 s back
        t0, n0 = older[-1] if older else h[0]
        dt = (t1 - t0) * 1e-9
        return (n1 - n0) / dt if dt > 0 else float("nan")

    @property
    def rotor_speed_rad_s(self) -> float:
        return self.joiner.omega_rad_s

    # -- verdict ------------------------------------------------------------------------
    def evaluate(self) -> Verdict:
        """The current verdict from the averaged window against the baseline."""
        cfg = self.config
        if self.baseline is None:
            if cfg.baseline == "learn":
                if self.revolutions == 0:
                    return Verdict("waiting", OK, "waiting for rotor data")
                return Verdict("learning", OK, f"learning the baseline: {self._learn_n}/"
                               f"{cfg.learn_revs} revolutions")
            return Verdict("waiting", OK, "waiting for the model baseline (feature map "
                           f"{self.map_state})")
        if not self.window.full:
            return Verdict("averaging", OK, f"averaging: {self.window.count}/"
                           f"{self.window.length} revolutions")
        mean, se, _ = self.window.mean()
        zb = self.baseline.phasors
        delta = mean - zb
        sigma = np.sqrt(pooled_sigma(se) ** 2 + pooled_sigma(self.baseline.std_error) ** 2)
        classes = classify_changes(zb, mean, self.layout)
        significant = bool((classes.magnitude_class == SIGNIFICANT).any())
        v = Verdict("healthy", OK, "", None, classes, delta, sigma, mean, self.last_stamp_ns)
        if self.isolator is None:
            changed, norm = detect_changes(delta, sigma, cfg.isolation, self.layout)
            if changed.any():
                c, n = np.unravel_index(int(np.argmax(norm)), norm.shape)
                v.state = "no_map"
                v.level = ERROR if significant else WARN
                v.message = (f"change detected ({self.layout.names[c]} {n}/rev, "
                             f"{norm[c, n]:.3g} x Table 2 bound); fault cannot be named yet: "
                             f"feature map {self.map_state}"
                             + (f" ({self.map_error})" if self.map_error else ""))
            else:
                v.message = f"rotor healthy (feature map {self.map_state})"
            return v
        iso = self.isolator.isolate(delta, sigma)
        v.isolation = iso
        if not iso.detected:
            name, n, val = iso.largest
            v.message = (f"rotor healthy: no change above the detection threshold "
                         f"(largest {name} {n}/rev at {val:.2g} x Table 2 bound)")
            return v
        b, r = iso.best, iso.runner_up
        ru = f"; runner-up {r.describe()} ({r.probability:.2f})" if r else ""
        if iso.poor_match:
            v.state = "poor_match"
            v.message = (f"poor match, possibly more than one fault: best single explanation "
                         f"{b.describe()}, {100 * b.relative_residual:.0f} % of the change "
                         f"unexplained{ru}")
        else:
            v.state = "fault"
            v.message = f"{b.describe()}, confidence {b.probability:.2f}{ru}"
        v.level = ERROR if significant else WARN
        return v

    # -- diagnostics content ------------------------------------------------------------
    def reports(self, stale: bool = False, stale_for_s: float = 0.0,
                verdict: Verdict | None = None) -> list:
        """The four kinds of status (ROS-free): fault isolation, track and balance, one per
        blade, data. ``stale``: no data for a while (the caller's clock decides)."""
        v = verdict or self.evaluate()
        out = [self._isolation_report(v, stale), self._track_report(v)]
        out += [self._blade_report(v, k) for k in range(1, self.layout.n_blades + 1)]
        out.append(self._data_report(stale, stale_for_s))
        return out

    def _isolation_report(self, v: Verdict, stale: bool) -> StatusReport:
        vals = [("state", v.state), ("baseline", self.baseline.source if self.baseline else
                                     f"{self.config.baseline} (pending)"),
                ("averaged_revolutions", str(self.window.count)),
                ("feature_map", self.map_state)]
        if self.baseline is not None and self.feature_map is not None \
                and self.baseline.source != "model":
            # a learned/loaded baseline far from the map's model: flight condition mismatch?
            d = np.abs(self.baseline.phasors - self.feature_map.baseline) / self.layout.scale[:, None]
            vals.append(("baseline_vs_model_max_x_table2", f"{float(np.nanmax(d)):.3g}"))
        iso = v.isolation
        if iso is not None:
            vals += [("changed_entries", str(iso.n_changed)),
                     ("explained_chi2", f"{iso.explained_chi2:.4g}"),
                     ("largest_change", f"{iso.largest[0]} {iso.largest[1]}/rev"),
                     ("largest_change_x_table2", f"{iso.largest[2]:.4g}")]
            for tag, h in (("fault", iso.best), ("runner_up", iso.runner_up)):
                if h is not None:
                    vals += [(f"{tag}_kind", h.kind),
                             (f"{tag}_blades", ",".join(str(b) for b in h.blades)),
                             (f"{tag}_magnitude", f"{h.magnitude:.4g}"),
                             (f"{tag}_unit", h.unit),
                             (f"{tag}_confidence", f"{h.probability:.3f}"),
                             (f"{tag}_unexplained", f"{h.relative_residual:.3g}")]
            if iso.best is not None:
                vals.append(("poor_match", str(iso.poor_match).lower()))
        msg = v.message + (" (stale: no new data)" if stale else "")
        return StatusReport(NAME_PREFIX + "fault isolation", v.level, msg, vals)

    def _track_report(self, v: Verdict) -> StatusReport:
        name = NAME_PREFIX + "track and balance"
        if v.mean is None:
            return StatusReport(name, OK, "no averaged data yet", [])
        L = self.layout
        vals, worst_c, words = [], NEGLIGIBLE, []
        for ch in ("hub_fx", "hub_fy", "hub_fz", "hub_mx", "hub_my", "hub_mz"):
            c = L.index[ch]
            level = float(np.abs(v.mean[c, 1]))
            cls = int(classify_levels(level, tuple(L.thresholds[c]))) \
                if np.isfinite(level) else NEGLIGIBLE
            kind = L.kind[c]
            paper = level * units.TO_PAPER[kind]
            unit = "N" if kind == "force" else "N m"
            vals += [(f"{ch}_1p", f"{level:.4g} {unit}"),
                     (f"{ch}_1p_paper", f"{paper:.4g} {units.PAPER_UNIT[kind]}"),
                     (f"{ch}_1p_class", ["negligible", "moderate", "significant"][cls]),
                     (f"{ch}_1p_change", f"{float(np.abs(v.delta[c, 1])):.4g} {unit}")]
            worst_c = max(worst_c, cls)
            if cls >= MODERATE:
                words.append(f"{ch[4:].upper()} {paper:.0f} {units.PAPER_UNIT[kind]}")
        if worst_c == NEGLIGIBLE:
            msg = "1/rev hub forces and moments negligible (Table 2): in track and balance"
        else:
            msg = (f"1/rev hub loads {['', 'moderate', 'significant'][worst_c]}: "
                   + ", ".join(words) + " — rotor out of track or balance")
        return StatusReport(name, {NEGLIGIBLE: OK, MODERATE: WARN, SIGNIFICANT: ERROR}[worst_c],
                            msg, vals)

    def _blade_report(self, v: Verdict, k: int) -> StatusReport:
        name = f"{NAME_PREFIX}blade {k}"
        if v.classes is None:
            return StatusReport(name, OK, "no averaged data yet", [])
        L, cl = self.layout, v.classes
        vals, tip_cols = [], []
        for ch in TIP_CHANNELS + LOAD_CHANNELS:
            c = L.index[f"blade_{k}/{ch}"]
            if ch in TIP_CHANNELS:
                tip_cols.append(c)
            d = np.abs(np.nan_to_num(v.delta[c]))
            n = int(np.argmax(d))
            vals += [(f"{ch}_change", cl.cell(c, "magnitude")),
                     (f"{ch}_phase_change", cl.cell(c, "phase")),
                     (f"{ch}_largest_delta", f"{d[n]:.4g} at {n}/rev"),
                     (f"{ch}_largest_delta_x_table2", f"{d[n] / L.scale[c]:.4g}")]
        w = cl.worst(tip_cols)
        cells = []
        for c in tip_cols:
            mag, ph = cl.cell(c), cl.cell(c, "phase")
            parts = ([mag] if mag != "~" else []) + ([f"phase {ph}"] if ph != "~" else [])
            if parts:
                cells.append(f"{L.quantity[c]} " + " ".join(parts))
        msg = ("tip response unchanged (Table 2 negligible)" if not cells
               else "tip response changed (Table 2): " + "; ".join(cells))
        return StatusReport(name, {NEGLIGIBLE: OK, MODERATE: WARN, SIGNIFICANT: ERROR}[w], msg,
                            vals)

    def _data_report(self, stale: bool, stale_for_s: float) -> StatusReport:
        js = self.joiner.stats
        rate = self.sample_rate_hz
        w = self.rotor_speed_rad_s
        spr = rate / (w / (2 * np.pi)) if np.isfinite(rate) and np.isfinite(w) and w > 0 \
            else float("nan")
        skipped = sum(self.skipped.values())
        vals = [("sample_rate_hz", f"{rate:.1f}"), ("samples_per_rev", f"{spr:.1f}"),
                ("rotor_speed_rad_s", f"{w:.4g}"),
                ("revolutions_processed", str(self.revolutions)),
                ("revolutions_skipped", str(skipped)),
                ("skipped_too_few_samples", str(self.skipped["samples"])),
                ("skipped_azimuth_gap", str(self.skipped["gap"])),
                ("skipped_all_nan", str(self.skipped["nan"])),
                ("leading_partial_revolutions", str(self.segmenter.leading_partial)),
                ("channel_fits_dropped", str(self.channel_fits_dropped)),
                ("nan_values", str(js.nan_values)), ("nan_samples", str(js.nan_rows)),
                ("duplicates", str(js.duplicates)), ("late_samples", str(js.late)),
                ("azimuth_interpolated", str(js.interpolated)),
                ("unsynchronised", str(js.unsynchronised)),
                ("buffer_overflow", str(self.tach.overflow + self.loads.overflow
                                        + self.hub.overflow)),
                ("stream_restarts", str(self.joiner.restarts)),
                ("last_stamp_s", f"{self.last_stamp_ns * 1e-9:.3f}")]
        name = NAME_PREFIX + "data"
        if stale:
            return StatusReport(name, STALE, f"no rotor data for {stale_for_s:.1f} s", vals)
        if self.revolutions == 0 and self.tach.total == 0:
            return StatusReport(name, STALE, "no rotor data received yet", vals)
        total = self.revolutions + skipped
        level = WARN if total and skipped > 0.1 * total else OK
        msg = (f"{rate:.0f} samples/s, {self.revolutions} revolutions processed, "
               f"{skipped} skipped, {js.nan_values} NaN values")
        return StatusReport(name, level, msg, vals)

