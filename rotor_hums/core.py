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
    reports = status_reports(core, verdict=verdict)   # rotor_hums.reports: /diagnostics

or, with samples already joined (``stamp_ns (M,)``, ``azimuth (M,)`` blade-1 azimuth
wrapped to [0, 2 pi), ``values (M, C)`` in :class:`~rotor_hums.channels.ChannelLayout`
order): ``core.feed(stamp_ns, azimuth, values, omega)``.

The pipeline's parts, one module each: the intake checks every message and counts and
marks bad input (:mod:`rotor_hums.ingest.intake`); the assembly joins the streams, cuts
and fits revolutions and passes on the clean ones (:mod:`rotor_hums.ingest.assembly`); the
data status reports the problems and each stream's presence and lateness
(:mod:`rotor_hums.ingest.status`); the averaging window with its change-point test and the
baseline (:mod:`rotor_hums.monitor.window`) feed the verdict
(:mod:`rotor_hums.monitor.verdict`); the usage (regimes, fatigue damage, exceedances) is
fed by the intake with every flight-condition message and load batch it accepts
(``core.usage``, :mod:`rotor_hums.usage.tracker`; not by ``feed``, which has no flight
condition). Settings: :class:`~rotor_hums.hums_config.HumsConfig`.
"""
from __future__ import annotations

from .channels import ChannelLayout
from .features import features_of
from .hums_baseline import Baseline
from .hums_config import BASELINE_MODES, HumsConfig
from .ingest.assembly import RevolutionAssembly
from .ingest.status import DataStatus
from .monitor.verdict import Monitor
from .usage.tracker import UsageTracker


class HumsCore(DataStatus, RevolutionAssembly, Monitor):
    """The HUMS pipeline for one rotor (see the module docstring).

    Parameters
    ----------
    config : HumsConfig, optional
        The settings (default: ``HumsConfig()``).
    feature_map : FeatureMap or FeatureAtlas, optional
        Installed by :meth:`set_feature_map` (later, when it is built, otherwise).
    baseline : Baseline, optional
        The baseline to judge against; without it, ``config.baseline`` says: learned, the
        model's, or loaded from the file it names.
    """

    def __init__(self, config: HumsConfig | None = None, feature_map=None,
                 baseline: Baseline | None = None):
        config = config if config is not None else HumsConfig()
        self.config = config
        self.layout = ChannelLayout(config.n_blades)
        self.features = features_of(self.layout, config.fit.n_harmonics + 1)
        #: regimes and structural usage of the loads and flight conditions taken in
        self.usage = UsageTracker(config.n_blades)
        self._init_intake(config)
        self._init_assembly(config)
        self._init_status(config)
        self._init_monitor(config)
        self._init_verdict()
        mode = config.baseline
        if baseline is not None:
            self.baseline = baseline
        elif mode not in BASELINE_MODES:
            self.baseline = Baseline.load(mode, self.layout)
        if feature_map is not None:
            self.set_feature_map(feature_map)
