"""The averaging window of the HUMS: change-point admission, baseline learning, the feature map.

**Change-point restart of the averaging window.** Each clean revolution is tested against
the mean of the window (whitened chi-square of the difference over every channel and
harmonic, the scatter from the window itself or the learned baseline, floored at the
isolation's noise floor; a change when it exceeds its expectation by ``change_sigma``
standard deviations). A first disagreeing revolution is held back (verdict ``changing``,
WARN, no fault named); if the next disagrees too, the rotor changed: the window restarts
with the two (verdict ``averaging``, WARN, until it is full again), so a window never mixes
two rotor states and an old fault is not reported after a switch (the two-in-a-row rule of
a control chart). If the next agrees with the window instead, the held one was an outlier
and is dropped. The window (and a baseline being learned) also restarts when the
revolution assembly says so (:mod:`rotor_hums.ingest.assembly`: a stream restart, a gap,
a stream missing) and on ``reconfigure``.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..averaging import PhasorWindow
from ..change_point import ChangePointTest, pooled_sigma
from ..channels import ChannelLayout
from ..features import InvariantFeatures
from ..hums_baseline import Baseline
from ..hums_config import HumsConfig
from ..isolation import Isolator
from ..maps.feature_map import FeatureMap
from .naming import NamingMemory


class WindowMonitor:
    """The averaging window and the baseline of :class:`~rotor_hums.core.HumsCore` (the
    module docstring)."""

    #: revolutions the window must hold before the change-point test is made
    MIN_TEST_REVS = 3

    config: HumsConfig
    layout: ChannelLayout
    features: InvariantFeatures
    # the intake's and the assembly's side (rotor_hums.ingest)
    flight: tuple
    _stream_cols: tuple
    _count: Callable[..., None]
    _note_used_counts: Callable[..., None]

    def _init_monitor(self, config: HumsConfig) -> None:
        L = self.layout
        self._change_test = ChangePointTest(self.layout.scale, self.features.mask)
        H = config.fit.n_harmonics + 1
        self.window = PhasorWindow(config.average_revs, L.n_channels, H)
        self._learn: list = []
        self._learn_n = 0
        self.baseline: Baseline | None = None
        self.feature_map: FeatureMap | None = None
        self.atlas = None                     # FeatureAtlas when the map covers the envelope
        self._iso_key = None                  # atlas cell the isolator was built for
        self.isolator: Isolator | None = None
        #: what the current rotor state has named on each blade set
        self.naming = NamingMemory()
        #: model+learn: the learned baseline waiting for the model check, and the outcome
        self._learned_pending: Baseline | None = None
        self.baseline_note = ""
        self.map_state = "none"               # none | building | ready | failed
        self.map_error = ""
        self.revolutions_used = 0
        self.averaging_restarts = 0
        self.restart_reason = ""
        self._restart_pending_msg = ""        # why the window is refilling ('' = start-up)
        self._suspect: tuple | None = None    # (phasors (C, H), rev, n_samples) held back

    # -- configuration ------------------------------------------------------------------
    def set_feature_map(self, fm) -> None:
        """Install a feature map or a :class:`~rotor_hums.maps.atlas.FeatureAtlas` (maps
        over the envelope: the isolator follows the flight condition), and the model
        baseline if ``baseline='model'``."""
        if hasattr(fm, "at"):
            self.atlas = fm
            self._iso_key = None
            self._sync_isolator()
        else:
            self.atlas = None
            self._install_map(fm)
        self.map_state = "ready"
        if self.config.baseline == "model" and self.baseline is None:
            fm = self.feature_map
            self.baseline = Baseline(fm.baseline.copy(), np.zeros(fm.baseline.shape), 0,
                                     "model", self.layout.names, dict(fm.flight))

    def _install_map(self, fm) -> None:
        self.feature_map = fm
        self.isolator = Isolator(fm, self.config.isolation, self.layout)

    def _sync_isolator(self) -> None:
        """With an atlas: the isolator of the atlas cell of the current flight condition
        (rebuilt only when the cell or its rounded weights change)."""
        if self.atlas is None:
            return
        key = self.atlas.cell_key(*self.flight)
        if key != self._iso_key or self.isolator is None:
            self._install_map(self.atlas.at(*self.flight))
            self._iso_key = key

    # -- baseline and restarts ----------------------------------------------------------
    def map_failed(self, reason: str) -> None:
        self.map_state, self.map_error = "failed", reason

    def reset_baseline(self) -> None:
        """Forget the baseline (and learn it again if the mode is 'learn')."""
        self._learn, self._learn_n = [], 0
        self._learned_pending = None
        if self._learns:
            self.baseline = None

    def reconfigure(self, **isolation_settings) -> None:
        """Change isolation settings (names of :class:`IsolationSettings`) while running;
        the averaging restarts, so no verdict mixes two configurations."""
        iso = self.config.isolation
        for k, v in isolation_settings.items():
            if not hasattr(iso, k):
                raise KeyError(f"unknown isolation setting {k!r}")
            setattr(iso, k, v)
        self.restart_averaging("configuration change")

    def restart_averaging(self, reason: str) -> None:
        """Empty the averaging window (and a baseline being learned); counted, reason kept."""
        self.window.reset()
        self._suspect = None
        self.naming.reset()
        if self.baseline is None and self._learns and self._learned_pending is None:
            self._learn, self._learn_n = [], 0
        self.averaging_restarts += 1
        self.restart_reason = reason
        self._restart_pending_msg = reason

    def restart_at_change(self, keep: int, reason: str) -> None:
        """Restart the window at a change point inside it: keep its ``keep`` newest
        revolutions (those after the change), forget the rest and what the rotor state
        named; counted, reason kept."""
        self.window.keep_last(keep)
        self._suspect = None
        self.naming.reset()
        self.averaging_restarts += 1
        self.restart_reason = reason
        self._restart_pending_msg = reason

    def required_streams(self) -> tuple:
        """Streams (:data:`~rotor_hums.ingest.status.STREAMS` order) a revolution must carry
        to be used: those with a channel in the baseline (all three while learning, and for
        the model's)."""
        b = self.baseline
        if b is None:
            return (True, True, True)
        finite = np.isfinite(b.phasors).any(axis=1)                 # (C,)
        return tuple(bool(finite[cols].any()) for cols in self._stream_cols)

    # -- using clean revolutions ----------------------------------------------------------
    def _agree(self, Zb, ref) -> np.ndarray:
        """Which revolutions ``Zb (k, C, H)`` fit the window ``ref (R, C, H)``
        (:meth:`rotor_hums.change_point.ChangePointTest.agree`); ``(k,)`` bool."""
        F = self.features
        return self._change_test.agree(F.transform(Zb, masked=False),
                                       F.transform(ref, masked=False), self.baseline,
                                       self.config.isolation, self.config.change_sigma)

    def _admit(self, Z, revs, ns) -> None:
        """Clean revolutions ``Z (R, C, H)`` in order: the change-point test (module
        docstring) against the window, then learning and averaging. The reference of the
        test is the window as it stands at the start of a run (recomputed after a
        restart), so a batch costs a few array operations, not one per revolution."""
        R = Z.shape[0]
        test_on = self.config.change_sigma > 0
        i = 0
        while i < R:
            ref = self.window.contents()
            testing = test_on and ref.shape[0] >= self.MIN_TEST_REVS
            agree = self._agree(Z[i:], ref) if testing else np.ones(R - i, dtype=bool)
            if testing and agree.all():
                # the common case: the rest agrees with the window (a held-back one was
                # then a lone outlier)
                if self._suspect is not None:
                    self._suspect = None
                    self._count("excluded_outlier")
                self._push_arrays(Z[i:], revs[i:], ns[i:])
                return
            seg = []
            j = i
            while j < R:
                item = (Z[j], int(revs[j]), int(ns[j]))
                if not testing:
                    if self._suspect is not None:
                        seg.append(self._suspect)
                        self._suspect = None
                    seg.append(item)
                    j += 1
                    if test_on and ref.shape[0] + len(seg) >= self.MIN_TEST_REVS:
                        break                      # enough to test from now on
                    continue
                if agree[j - i]:
                    if self._suspect is not None:  # it was a lone outlier
                        self._suspect = None
                        self._count("excluded_outlier")
                    seg.append(item)
                    j += 1
                    continue
                if self._suspect is None:
                    self._suspect = item
                    j += 1
                    continue
                first, self._suspect = self._suspect, None   # two in a row: a change
                self._push_many(seg)
                seg = []
                self.restart_averaging(f"a change of the rotor response at revolution "
                                       f"{first[1]}")
                seg = [first, item]
                j += 1
                break
            self._push_many(seg)
            i = j

    def _push_many(self, items) -> None:
        """Learn and average revolutions ``[(phasors (C, H), rev, n_samples)]``."""
        if items:
            self._push_arrays(np.stack([z for z, _, _ in items]),
                              np.array([r for _, r, _ in items], dtype=np.int64),
                              [n for _, _, n in items])

    def _push_arrays(self, Zs, revs, ns) -> None:
        """Learn and average revolutions ``Zs (k, C, H)``, numbers ``revs (k,)``, sample
        counts ``ns (k,)``."""
        k = Zs.shape[0]
        if k == 0:
            return
        self.revolutions_used += k
        self._note_used_counts(ns)
        if self.baseline is None and self._learns and self._learned_pending is None:
            need = self.config.learn_revs - self._learn_n
            take = Zs[:need]
            self._learn.append(take)
            self._learn_n += take.shape[0]
            if self._learn_n >= self.config.learn_revs:
                learned = Baseline.from_revolutions(
                    np.concatenate(self._learn), "learned", self.layout.names,
                    {"advance_ratio": self.flight[0],
                     "thrust_coefficient_over_solidity": self.flight[1]})
                self._learn = []
                if self.config.baseline == "learn":
                    self._set_baseline(learned)
                else:
                    self._learned_pending = learned
                    self._resolve_learned()
        self.window.push(Zs, revs)
        if self.window.full:
            self._restart_pending_msg = ""

    @property
    def _learns(self) -> bool:
        """Whether the baseline mode learns from the first revolutions."""
        return self.config.baseline in ("learn", "model+learn")

    def _set_baseline(self, b: Baseline) -> None:
        self.baseline = b
        if self.config.baseline_save_path and b.source == "learned":
            b.save(self.config.baseline_save_path)

    def _model_baseline(self) -> Baseline:
        fm = self.feature_map
        assert fm is not None                 # called once the isolator (a map) exists
        return Baseline(fm.baseline.copy(), np.zeros(fm.baseline.shape), 0, "model",
                        self.layout.names, dict(fm.flight))

    def _resolve_learned(self) -> None:
        """model+learn: accept the learned baseline when the isolation finds no fault in it
        against the model prior (identical blades), else judge against the model and say
        the rotor started faulty. Waits for the feature map."""
        b = self._learned_pending
        if b is None:
            return
        self._sync_isolator()
        if self.isolator is None:
            if self.map_state in ("none", "failed"):       # nothing to check it with
                self._learned_pending = None
                self.baseline_note = (f"learned; not checked against the model (feature map "
                                      f"{self.map_state})")
                self._set_baseline(b)
            return
        F = self.features
        assert self.feature_map is not None   # the isolator was built from it
        delta = F.transform(b.phasors) - F.transform(self.feature_map.baseline)
        sigma = F.noise(pooled_sigma(b.std_error))
        iso = self.isolator.isolate(delta, sigma)
        self._learned_pending = None
        if iso.detected and iso.findings:
            what = "; ".join(f.describe() for f in iso.findings)
            self.baseline_note = (f"the rotor differed from the model's identical blades from "
                                  f"the start ({what}): learned baseline refused, judged "
                                  "against the model")
            self._set_baseline(self._model_baseline())
        else:
            self.baseline_note = ("learned; no fault in it against the model's identical "
                                  "blades")
            self._set_baseline(b)
