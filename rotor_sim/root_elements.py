"""Root elements of the articulated blade: pitch-link spring, lag damper, hinge friction.

The *linear* pitch-link spring and lag damper are part of the finite-element model (and
so of the modal stiffness and damping). A :class:`~rotor_sim.blade.RootNonlinearity`
modifies them or adds to them:

* ``freeplay_spring`` on ``pitch``: the pitch-link moment is ``K dz(phi)`` instead of
  ``K phi``, with ``dz`` a dead band of half-width ``value`` (rad);
* ``freeplay_damper`` on ``lag``: the damper moment is ``C dz(zeta_dot)`` instead of
  ``C zeta_dot`` (dead band ``value`` in rad/s);
* ``coulomb`` on ``pitch``, ``lag`` or ``flap``: an extra moment
  ``-value * sat(qdot / smoothing)`` (N m), the sign function regularised by ``tanh``.

The generalised forces are the difference to the linear element, projected on the modes
with the root values of the mode shapes (hinge slopes, root twist).
"""
from __future__ import annotations

import numpy as np

DOFS = ("pitch", "lag", "flap")
KINDS = ("freeplay_spring", "freeplay_damper", "coulomb")


def dead_band(x, width, smoothing=0.0):
    """Symmetric dead band: 0 for |x| < width, x - sign(x) width outside.

    With ``smoothing > 0`` the corners are rounded over that scale (C1), which keeps
    Newton and Runge-Kutta well behaved. Returns (value, derivative).
    """
    if smoothing <= 0.0:
        val = np.where(x > width, x - width, np.where(x < -width, x + width, 0.0))
        der = np.where(np.abs(x) > width, 1.0, 0.0)
        return val, der
    s = smoothing
    sp = lambda z: s * np.logaddexp(0.0, z / s)        # noqa: E731  softplus
    sig = lambda z: 0.5 * (1 + np.tanh(0.5 * z / s))    # noqa: E731
    val = sp(x - width) - sp(-x - width)
    der = sig(x - width) + sig(-x - width)
    return val, der


class RootElements:
    """Nonlinear root elements of every blade, evaluated on modal coordinates.

    ``model``: the :class:`~rotor_sim.rotor_model.RotorModel` of ``blades`` (its
    ``root_twist``, ``root_slope_lag`` and ``root_slope_flap`` are set). Only those three
    root shapes are kept, never the model itself: the model holds its root elements
    (``model.root``), and a reference back would make every model a reference cycle,
    whose arrays (several MB: operators, the collocation Jacobian) only the cyclic garbage
    collector frees -- a re-trimming sim then grows by megabytes per solve.
    """

    def __init__(self, blades, model):
        self._shapes = {"pitch": model.root_twist, "lag": model.root_slope_lag,
                        "flap": model.root_slope_flap}
        self.items = []   # (blade index, RootNonlinearity)
        for b, blade in enumerate(blades):
            for nl in blade.root_nonlinearities:
                if nl.dof not in DOFS or nl.kind not in KINDS:
                    raise ValueError(f"bad root nonlinearity {nl}; dof in {DOFS}, kind in {KINDS}")
                self.items.append((b, nl))
        self.k_pitch = np.array([bl.pitch_link_stiffness_n_m_rad for bl in blades])
        self.c_lag = np.array([bl.lag_damper_n_m_s_rad for bl in blades])

    @property
    def is_linear(self) -> bool:
        return not self.items

    def _shape(self, dof):
        return self._shapes[dof]

    def coordinates(self, q, qd):
        """Root twist, lag and flap hinge angles and rates, each ``(Nb, N)``."""
        out = {}
        for dof in DOFS:
            sh = self._shape(dof)
            out[dof] = np.einsum("bnm,bm->bn", q, sh)
            out[dof + "_rate"] = np.einsum("bnm,bm->bn", qd, sh)
        return out

    def moments(self, q, qd):
        """Moments the root elements exert on each blade, ``(Nb, N)`` per dof (N m).

        Sign: moment on the blade about the positive hinge axis (nose up, lead, flap up).
        """
        c = self.coordinates(q, qd)
        mom = {"pitch": -self.k_pitch[:, None] * c["pitch"],
               "lag": -self.c_lag[:, None] * c["lag_rate"],
               "flap": np.zeros_like(c["flap"])}
        for b, nl in self.items:
            val, _ = self._element(nl, b, c)
            mom[nl.dof][b] += val
        return mom

    def _element(self, nl, b, c):
        """Extra moment over the linear element and its derivative (against angle or rate)."""
        if nl.kind == "freeplay_spring":
            x = c[nl.dof][b]
            k = self.k_pitch[b]
            dz, ddz = dead_band(x, nl.value, nl.smoothing)
            return -k * (dz - x), -k * (ddz - 1.0)
        if nl.kind == "freeplay_damper":
            x = c[nl.dof + "_rate"][b]
            cz = self.c_lag[b]
            dz, ddz = dead_band(x, nl.value, nl.smoothing)
            return -cz * (dz - x), -cz * (ddz - 1.0)
        x = c[nl.dof + "_rate"][b]
        s = max(nl.smoothing, 1e-9)
        t = np.tanh(x / s)
        return -nl.value * t, -nl.value * (1 - t * t) / s

    def forces(self, q, qd, jacobian=False):
        """Generalised forces of the nonlinear root elements ``(Nb, N, nm)``."""
        Q = np.zeros_like(q)
        if jacobian:
            Jq = np.zeros(q.shape + q.shape[-1:])
            Jqd = np.zeros_like(Jq)
        if self.items:
            c = self.coordinates(q, qd)
            for b, nl in self.items:
                sh = self._shape(nl.dof)[b]
                val, der = self._element(nl, b, c)
                Q[b] += val[:, None] * sh[None, :]
                if jacobian:
                    blk = der[:, None, None] * np.outer(sh, sh)[None]
                    if nl.kind == "freeplay_spring":
                        Jq[b] += blk
                    else:
                        Jqd[b] += blk
        if jacobian:
            return Q, Jq, Jqd
        return Q
