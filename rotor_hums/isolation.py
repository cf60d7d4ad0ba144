"""Fault isolation: match the observed change pattern against the feature map.

Inputs: the observed change ``delta (C, H)`` (phasor difference, averaged window minus
baseline, SI, own azimuth for blade columns) and its noise ``sigma (C, H)`` (standard
deviation of the complex difference, from the revolution-to-revolution scatter).

**Normalisation.** Every entry is whitened by ``sqrt(sigma^2 + (floor * scale_c)^2)``,
``scale_c`` the Table 2 "negligible" bound of the channel's kind (0.25 in, 0.25 deg,
170 lb, 2500 lb-in; component loads by their kind). The measured noise makes the residual
a chi-square-like sum, so noisy channels cannot dominate and quiet, precise ones (hub
loads, component loads) carry the small faults; the floor (default 0.2 % of the Table 2
bound) makes the channels commensurate in engineering terms when the data are clean and
stands for the model's own accuracy. All channels and harmonics 0..8 are used.

**Hypotheses.** Each (kind, blade set) of the map is a path of signatures over magnitude,
``0 -> S(m_1) -> S(m_2) -> ...`` (piecewise linear, extrapolated by up to one segment past
the largest magnitude, within the kind's range). The best point of each path is found in
closed form per segment; its weighted residual ``r`` ranks the hypotheses.

**Outputs.** The best and runner-up hypotheses (different kind or blades), the estimated
magnitude, the relative residual ``rho`` (the fraction of the change, measured in Table 2
units, that the best point leaves unexplained, after removing what noise alone would leave:
an engineering measure, independent of how precise each channel is), and a confidence:
posterior probabilities ``p_j ~ exp(-(r_j - r_min) / s)`` over all hypotheses, with
``s = max(1, r_min / dof)`` inflating the noise when the best hypothesis does not fit to
within the noise (model or interpolation error). A change is *detected* when some entry
exceeds both ``detection_threshold x scale_c`` and ``detection_sigma x sigma``, or when the
best hypothesis explains more than ``detection_chi2`` of the whitened change
(``|x|^2 - r_min``, a generalised likelihood-ratio test: a small fault spread over many
channels, each within its noise, is still seen; for noise alone the statistic stays below
~10); otherwise the rotor is reported healthy. A poor match
(``rho > poor_match_threshold`` and the whitened residual significantly above its noise
expectation) is flagged: typically two faults at once.

Shapes: ``C`` channels, ``H`` harmonics, ``K`` hypotheses, ``G`` path segments.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .channels import DEFAULT_LAYOUT, ChannelLayout


@dataclass
class IsolationSettings:
    """Decision constants (node parameters of the same names)."""

    detection_threshold: float = 0.005    # x Table 2 negligible bound
    detection_sigma: float = 6.0          # x noise of the change
    detection_chi2: float = 30.0          # weighted change explained by the best fault
    noise_floor: float = 0.002            # x Table 2 negligible bound
    poor_match_threshold: float = 0.15    # relative residual
    extrapolation: float = 1.0            # segments past the largest map magnitude


@dataclass
class Hypothesis:
    """One candidate explanation: ``kind`` on ``blades`` at ``magnitude`` (kind's unit)."""

    kind: str
    blades: tuple
    magnitude: float
    unit: str
    residual: float            # weighted residual r
    relative_residual: float   # fraction of the change (Table 2 units, above noise) unexplained
    probability: float

    def describe(self) -> str:
        b = " and ".join(str(x) for x in self.blades)
        s = "s" if len(self.blades) > 1 else ""
        return (f"{self.kind.replace('_', ' ')} on blade{s} {b} "
                f"(~{self.magnitude:.3g} {self.unit})")


@dataclass
class Isolation:
    """Result of :meth:`Isolator.isolate`."""

    detected: bool
    best: Hypothesis | None = None
    runner_up: Hypothesis | None = None
    poor_match: bool = False
    n_changed: int = 0                          # entries above the detection rule
    largest: tuple = ("", 0, 0.0)               # (channel, harmonic, |delta| / scale)
    kind_probability: dict = field(default_factory=dict)
    explained_chi2: float = 0.0                 # |x|^2 - r_min (whitened)

    @property
    def confidence(self) -> float:
        return self.best.probability if self.best else 0.0


def detect_changes(delta, sigma, settings: IsolationSettings = IsolationSettings(),
                   layout: ChannelLayout = DEFAULT_LAYOUT):
    """Entries whose change is above ``detection_threshold x scale`` and
    ``detection_sigma x sigma``: ``(changed (C, H) bool, |delta| / scale (C, H))``."""
    a = np.abs(np.nan_to_num(np.asarray(delta)))
    sig = np.nan_to_num(np.asarray(sigma, dtype=float), nan=0.0)
    norm = a / layout.scale[:, None]
    changed = (norm > settings.detection_threshold) & (a > settings.detection_sigma * sig)
    return changed, norm


class Isolator:
    """Matches change patterns against a :class:`~rotor_hums.feature_map.FeatureMap`."""

    def __init__(self, feature_map, settings: IsolationSettings = IsolationSettings(),
                 layout: ChannelLayout = DEFAULT_LAYOUT):
        self.map = feature_map
        self.settings = settings
        self.layout = layout
        self.hypotheses = feature_map.candidates()
        s0, d, m0, dm, tlo, thi, owner = [], [], [], [], [], [], []
        for k, c in enumerate(self.hypotheses):
            m, S = c.magnitudes, c.signatures.reshape(len(c.magnitudes), -1)
            lo_r, hi_r = c.magnitude_range
            last = len(m) - 2
            for g in range(len(m) - 1):
                span = m[g + 1] - m[g]
                t_lo, t_hi = 0.0, 1.0
                if g == last:
                    t_hi = min(1.0 + settings.extrapolation, (hi_r - m[g]) / span)
                if g == 0 and m[0] < 0:
                    t_lo = max(-settings.extrapolation, (lo_r - m[0]) / span)
                s0.append(S[g])
                d.append(S[g + 1] - S[g])
                m0.append(m[g])
                dm.append(span)
                tlo.append(t_lo)
                thi.append(max(t_hi, t_lo))
                owner.append(k)
        self._S0 = np.array(s0)                       # (G, E)
        self._D = np.array(d)
        self._m0, self._dm = np.array(m0), np.array(dm)
        self._tlo, self._thi = np.array(tlo), np.array(thi)
        self._owner = np.array(owner)
        self._scale = np.broadcast_to(layout.scale[:, None],
                                      self.map.baseline.shape).ravel()    # (E,)

    def weights(self, sigma) -> np.ndarray:
        """Whitening weights ``(C, H)`` from the noise of the change."""
        sig = np.nan_to_num(np.asarray(sigma, dtype=float), nan=0.0)
        floor = self.settings.noise_floor * self.layout.scale[:, None]
        return 1.0 / np.sqrt(sig ** 2 + floor ** 2)

    def detect(self, delta, sigma):
        """``(changed (C, H) bool, |delta| / scale (C, H))`` (:func:`detect_changes`)."""
        return detect_changes(delta, sigma, self.settings, self.layout)

    def residuals(self, delta, sigma):
        """Best point of every hypothesis: ``(r (K,), magnitude (K,), |x|^2, dof, noise_r)``,
        ``noise_r`` the residual expected from the noise alone."""
        ok = np.isfinite(delta)
        w = np.where(ok, self.weights(sigma), 0.0).ravel()
        x = np.where(ok, delta, 0).ravel() * w                  # (E,)
        S0 = self._S0 * w
        D = self._D * w
        y = x - S0                                              # (G, E)
        dd = np.einsum("ge,ge->g", D.real, D.real) + np.einsum("ge,ge->g", D.imag, D.imag)
        dy = np.einsum("ge,ge->g", D.real, y.real) + np.einsum("ge,ge->g", D.imag, y.imag)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.where(dd > 0, dy / dd, 0.0)
        t = np.clip(t, self._tlo, self._thi)
        res = y - t[:, None] * D
        r = np.einsum("ge,ge->g", res.real, res.real) + np.einsum("ge,ge->g", res.imag, res.imag)
        mag = self._m0 + t * self._dm
        idx = np.lexsort((r, self._owner))           # by hypothesis, then residual
        first = np.r_[True, self._owner[idx][1:] != self._owner[idx][:-1]]
        sel = idx[first]                              # best segment of each hypothesis
        self._last = (sel, t, ok)
        best_r, best_m = r[sel], mag[sel]
        xx = float(np.vdot(x, x).real)
        sig = np.nan_to_num(np.asarray(sigma, dtype=float), nan=0.0).ravel()
        noise_r = float(np.sum((sig * w) ** 2))             # E[r] of noise alone
        n_real = int(ok.sum() * 2 - ok[:, 0].sum())         # steady terms are real
        return best_r, best_m, xx, max(n_real - 1, 1), noise_r

    def unexplained_fraction(self, delta, sigma, k: int) -> float:
        """Fraction of the change, in Table 2 units, that hypothesis ``k``'s best point
        leaves unexplained, after removing the part noise alone would leave; call after
        :meth:`residuals` with the same arguments."""
        sel, t, ok = self._last
        g = sel[k]
        fit = self._S0[g] + t[g] * self._D[g]
        inv = np.where(ok.ravel(), 1.0 / self._scale, 0.0)
        d = np.where(ok, delta, 0).ravel() * inv
        sig = np.nan_to_num(np.asarray(sigma, dtype=float), nan=0.0).ravel() * inv
        noise = float(np.sum(sig ** 2))
        res = float(np.sum(np.abs(d - fit * inv) ** 2))
        total = float(np.sum(np.abs(d) ** 2))
        return min(max(res - noise, 0.0) / max(total - noise, 1e-300), 1.0)

    def isolate(self, delta, sigma) -> Isolation:
        """Detect a change and name the most likely fault (see the module docstring)."""
        st = self.settings
        delta = np.asarray(delta)
        changed, norm = self.detect(delta, sigma)
        c, n = np.unravel_index(int(np.argmax(np.nan_to_num(norm))), norm.shape)
        largest = (self.layout.names[c], int(n), float(norm[c, n]))
        r, m, xx, dof, noise_r = self.residuals(delta, sigma)
        order = np.argsort(r)
        r_min = float(r[order[0]])
        explained = xx - r_min
        if not changed.any() and not explained > st.detection_chi2:
            return Isolation(False, n_changed=0, largest=largest, explained_chi2=explained)
        s = max(1.0, r_min / dof)
        p = np.exp(-(r - r_min) / s)
        p /= p.sum()
        hyp = []
        for k in order[:2]:
            c = self.hypotheses[k]
            rel = self.unexplained_fraction(delta, sigma, k)
            hyp.append(Hypothesis(c.kind, c.blades, float(m[k]), c.unit, float(r[k]), rel,
                                  float(p[k])))
        kind_p: dict[str, float] = {}
        for k, c in enumerate(self.hypotheses):
            kind_p[c.kind] = kind_p.get(c.kind, 0.0) + float(p[k])
        best = hyp[0]
        significant = r_min - noise_r > 4.0 * np.sqrt(2.0 * noise_r + 1e-12)
        return Isolation(True, best, hyp[1] if len(hyp) > 1 else None,
                         bool(best.relative_residual > st.poor_match_threshold and significant),
                         int(changed.sum()), largest, kind_p, explained)
