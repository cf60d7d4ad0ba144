"""The verdict of the HUMS: the averaged window against the baseline, isolated and classified.

Levels are those of :mod:`rotor_sim.status` (``OK`` 0 ... ``STALE`` 3, as diagnostic_msgs
defines them). Level rule of the verdict: OK healthy; WARN a change is detected (the
verdict names it), or the rotor response changed and the window is re-averaging; ERROR
when a Table 2 *significant* magnitude change is present, or the monitor cannot work.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rotor_sim.status import ERROR, OK, WARN

from ..change_point import SPLIT_T, pooled_sigma, split_point
from ..hums_config import HumsConfig
from ..isolation_types import Isolation, detect_changes
from ..thresholds import SIGNIFICANT, ChangeClasses, classify_changes
from .window import WindowMonitor


@dataclass
class Verdict:
    """The monitor's current conclusion (see the module docstring for the level rule)."""

    state: str          # waiting | learning | averaging | changing | healthy | fault |
                        # poor_match | no_map
    level: int
    message: str
    isolation: Isolation | None = None
    classes: ChangeClasses | None = None
    delta: np.ndarray | None = None       # (C, H) complex
    sigma: np.ndarray | None = None       # (C, H)
    mean: np.ndarray | None = None        # (C, H) complex, averaged window
    stamp_ns: int = 0
    #: the explanation: up to ``max_faults`` findings (kind or ambiguity group, blades)
    findings: list = field(default_factory=list)
    #: (advance ratio, C_T/sigma) the verdict was made at, and where the HUMS had it from
    flight: tuple | None = None


#: fewest revolutions in the window for the split test (a split needs two on each side)
MIN_SPLIT_REVS = 4


class Monitor(WindowMonitor):
    """The monitor of :class:`~rotor_hums.core.HumsCore`: the window and baseline
    (:class:`~rotor_hums.monitor.window.WindowMonitor`) and the verdict on them."""

    # the assembly's side (rotor_hums.ingest)
    revolutions: int
    last_stamp_ns: int

    def _init_verdict(self) -> None:
        self._verdict_cache: tuple | None = None

    # -- verdict ------------------------------------------------------------------------
    def evaluate(self) -> Verdict:
        """The current verdict: the averaged window's invariant features
        (:mod:`rotor_hums.features`) against the baseline's, isolated at the current
        flight condition."""
        cfg = self.config
        self._sync_isolator()
        if self._learned_pending is not None:
            self._resolve_learned()
        # nothing new since the last call: the same verdict (the node asks at its publish
        # rate, which at high real-time factors outpaces the revolutions)
        key = (self.revolutions_used, self.revolutions, self.averaging_restarts,
               self._suspect is None, self.flight, id(self.isolator), id(self.baseline),
               self.map_state)
        if self._verdict_cache is not None and self._verdict_cache[0] == key:
            return self._verdict_cache[1]
        v = self._evaluate(cfg)
        self._verdict_cache = (key, v)
        return v

    def _evaluate(self, cfg: HumsConfig) -> Verdict:
        if self.baseline is None:
            if self._learned_pending is not None:
                return Verdict("learning", OK, "baseline learned: waiting for the feature map "
                               f"({self.map_state}) to check it against the model")
            if self._learns:
                if self.revolutions_used == 0 and self._learn_n == 0:
                    return Verdict("waiting", OK, "waiting for rotor data" if
                                   self.revolutions == 0 else "waiting for clean rotor data "
                                   "(see the data status)")
                return Verdict("learning", OK, f"learning the baseline: {self._learn_n}/"
                               f"{cfg.learn_revs} revolutions")
            return Verdict("waiting", OK, "waiting for the model baseline (feature map "
                           f"{self.map_state})")
        if self._suspect is not None and self.window.full:
            return Verdict("changing", WARN, f"the rotor response changed at revolution "
                           f"{self._suspect[1]} beyond the noise of the average: confirming "
                           "(no verdict until it is confirmed or dismissed)")
        if not self.window.full:
            if self._restart_pending_msg:
                return Verdict("averaging", WARN, f"re-averaging after {self._restart_pending_msg}"
                               f": {self.window.count}/{self.window.length} revolutions")
            return Verdict("averaging", OK, f"averaging: {self.window.count}/"
                           f"{self.window.length} revolutions")
        mean, se, _ = self.window.mean()
        F = self.features
        zb = self.baseline.phasors
        if self.baseline.source == "model" and self.feature_map is not None:
            zb = self.feature_map.baseline            # the model at the current condition
        fb, fm_ = F.transform(zb), F.transform(mean)
        delta = fm_ - fb
        sigma = F.noise(np.sqrt(pooled_sigma(se) ** 2
                                + pooled_sigma(self.baseline.std_error) ** 2))
        classes = classify_changes(fb, fm_, self.layout)
        significant = bool((classes.magnitude_class == SIGNIFICANT).any())
        v = Verdict("healthy", OK, "", None, classes, delta, sigma, mean, self.last_stamp_ns,
                    flight=self.flight)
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
            v.message = (f"rotor healthy: no blade-to-blade or non-{self.layout.n_blades}/rev "
                         f"change above the detection threshold (largest {name} {n}/rev at "
                         f"{val:.2g} x Table 2 bound)")
            return v
        if self._split_window(iso, fb):
            return Verdict("averaging", WARN, f"re-averaging after {self._restart_pending_msg}"
                           f": {self.window.count}/{self.window.length} revolutions")
        revs = self.window.revolutions()
        first, last = (int(revs[0]), int(revs[-1])) if revs.size else (-1, -1)
        v.findings = [self.naming.name(f, first, last, cfg.isolation.credibility)
                      for f in iso.findings]
        if iso.poor_match:
            # the probabilities assume the explanation is complete: not quoted here
            where = sorted({b for f in v.findings for b in f.blades})
            v.state = "poor_match"
            v.message = (f"poor match, the explanation is incomplete: a change on blade(s) "
                         f"{', '.join(map(str, where))} that no set of up to "
                         f"{cfg.isolation.max_faults} mapped faults explains "
                         f"({100 * iso.unexplained:.0f} % unexplained); best partial "
                         "explanation: " + "; ".join(f.describe() for f in v.findings))
            v.level = ERROR if significant else WARN
            return v
        text = "; ".join(f"{f.describe()}, confidence {f.probability:.2f}" for f in v.findings)
        if len(v.findings) > 1:
            text = f"{len(v.findings)} faults: {text}"
        v.state = "fault"
        v.message = text
        v.level = ERROR if significant else WARN
        return v

    def _split_window(self, iso: Isolation, fb) -> bool:
        """Whether the window holds two rotor states along the change the isolation found
        (:func:`rotor_hums.change_point.split_point` above :data:`SPLIT_T`: a change too
        small for the per-revolution test, e.g. a small fault under noise); if so, the
        window restarts at the change point, so no verdict is made on a window mixing
        them."""
        R = self.window.count
        if R < MIN_SPLIT_REVS or iso.fitted is None:
            return False
        F = self.features
        Z = self.window.contents()
        d = (F.transform(Z) - fb).reshape(R, -1)
        var = self._change_test.scatter_var(Z, self.baseline, self.config.isolation)
        vf = F.noise(np.sqrt(var)) ** 2
        k, t = split_point(d, vf.ravel(), np.asarray(iso.fitted).ravel())
        if not abs(t) > SPLIT_T:
            return False
        rev = int(self.window.revolutions()[k])
        self.restart_at_change(R - k, f"a change of the rotor response at revolution {rev} "
                               f"within the averaging window (split statistic {abs(t):.1f})")
        return True
