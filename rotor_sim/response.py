"""Periodic blade response: harmonic balance and time marching (two independent methods).

The modal equations of every blade,

    M q'' + C q' + K q = Q(psi, q, q')          (M includes the apparent mass)

are solved for the steady periodic response at a fixed control setting and inflow.

* :class:`HarmonicBalance` — trigonometric collocation (Fourier pseudo-spectral) on
  ``n_time`` equally spaced azimuths per revolution: derivatives by the exact spectral
  differentiation matrices, the nonlinear residual by Newton's method with the analytic
  Jacobian. Blades are independent at fixed inflow, so the Newton systems are solved as a
  batch of per-blade dense systems. A frozen factorisation can be reused (chord Newton)
  when the operating point moves a little (trim iterations).
* :func:`rotor_sim.time_march.time_march_periodic` — fourth-order Runge-Kutta in time with a
  shooting (Newton) iteration on the initial state until one revolution maps the state
  onto itself. It shares only the equations of motion with the harmonic balance, so the
  two cross-check each other; it is the method for non-smooth root elements (freeplay,
  friction).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .aerodynamics import angle_of_attack, leishman_beddoes_lag
from .rotor_model import OperatingPoint, RotorModel


def spectral_derivative_matrices(n: int):
    """First and second derivative matrices (against psi) of the N-point Fourier interpolant."""
    k = np.fft.fftfreq(n, d=1.0 / n)
    k1 = k.copy()
    if n % 2 == 0:
        k1[n // 2] = 0.0                  # odd derivative of the Nyquist mode vanishes
    eye = np.eye(n)
    F = np.fft.fft(eye, axis=0)
    D1 = np.real(np.fft.ifft(1j * k1[:, None] * F, axis=0))
    D2 = np.real(np.fft.ifft(-(k ** 2)[:, None] * F, axis=0))
    return D1, D2


@dataclass
class PeriodicResponse:
    """Modal response of every blade over one revolution on the azimuth grid ``psi``."""

    psi: np.ndarray          # (N,) blade-1 azimuth
    q: np.ndarray            # (Nb, N, nm)
    qd: np.ndarray           # (Nb, N, nm) time derivatives (1/s)
    qdd: np.ndarray          # (Nb, N, nm)
    iterations: int
    residual: float
    method: str
    alpha_lag: np.ndarray | None = None


class HarmonicBalance:
    """Newton collocation solver of the periodic modal equations of a :class:`RotorModel`."""

    def __init__(self, model: RotorModel):
        self.model = model
        self.n = model.options.n_time
        self.psi = 2 * np.pi * np.arange(self.n) / self.n
        D1, D2 = spectral_derivative_matrices(self.n)
        O = model.omega
        self.D1, self.D2 = O * D1, O * O * D2            # d/dt, d2/dt2
        self._lu: list | None = None

    def rates(self, q):
        return (np.einsum("nm,bmi->bni", self.D1, q), np.einsum("nm,bmi->bni", self.D2, q))

    def _alpha_lag(self, q, qd, op):
        """Leishman-Beddoes circulatory lag for the current iterate (None if quasi-steady)."""
        m = self.model
        if m.options.aero != "leishman_beddoes":
            return None
        kin = m.kinematics_and_loads(q, qd, op, self.psi)
        chord = m.chord[:, None, None]
        alpha = angle_of_attack(kin["u_t"], kin["u_p"], kin["theta"], kin["theta_dot"], chord)
        speed = np.sqrt(kin["u_t"] ** 2 + kin["u_p"] ** 2)
        dt = 2 * np.pi / (m.omega * self.n)
        # unwrap along azimuth so the recursion sees increments, not 180 deg jumps
        return leishman_beddoes_lag(np.unwrap(alpha, axis=1, period=np.pi), speed, chord, dt,
                                    speed / m.rotor.speed_of_sound_m_s)

    def residual(self, q, op: OperatingPoint, jacobian=False, alpha_lag=None):
        m = self.model
        qd, qdd = self.rates(q)
        out = m.kinematics_and_loads(q, qd, op, self.psi, jacobian=jacobian, alpha_lag=alpha_lag)
        R = (np.einsum("bij,bnj->bni", m.M, qdd) + np.einsum("bij,bnj->bni", m.C, qd)
             + np.einsum("bij,bnj->bni", m.K, q) - out["Q"])
        if not jacobian:
            return R, None
        nb, n, nm = q.shape
        A0 = m.K[:, None] - out["dQ_dq"]                    # (Nb, N, nm, nm)
        A1 = m.C[:, None] - out["dQ_dqd"]
        J = (np.einsum("nk,bij->bnikj", self.D2, m.M)
             + np.einsum("nk,bnij->bnikj", self.D1, A1))
        idx = np.arange(n)
        J[:, idx, :, idx, :] += A0.transpose(1, 0, 2, 3)
        return R, J.reshape(nb, n * nm, n * nm)

    def _backtrack(self, q, dq, R, op, alpha_lag, max_halvings=8):
        """Damped Newton step for non-smooth root elements (freeplay, friction): halve the
        step, per blade, until the residual norm no longer grows."""
        r0 = np.sqrt(np.sum(R ** 2, axis=(1, 2)))
        fac = np.ones(q.shape[0])
        for _ in range(max_halvings):
            R1, _ = self.residual(q + fac[:, None, None] * dq, op, alpha_lag=alpha_lag)
            worse = np.sqrt(np.sum(R1 ** 2, axis=(1, 2))) > r0
            if not worse.any():
                break
            fac = np.where(worse, 0.5 * fac, fac)
        return fac[:, None, None] * dq

    def solve(self, op: OperatingPoint, q0=None, tol=1e-10, max_iter=40, reuse_jacobian=False):
        """Periodic response at ``op``; ``q0`` warm start; ``reuse_jacobian`` for chord Newton."""
        m = self.model
        nb, n, nm = m.nb, self.n, m.n_modes
        q = np.zeros((nb, n, nm)) if q0 is None else np.array(q0, dtype=float)
        scale = None
        alpha_lag = None
        it = 0
        res_norm = np.inf
        for it in range(1, max_iter + 1):
            if m.options.aero == "leishman_beddoes":
                qd, _ = self.rates(q)
                alpha_lag = self._alpha_lag(q, qd, op)
            need_j = not (reuse_jacobian and self._lu is not None)
            R, J = self.residual(q, op, jacobian=need_j, alpha_lag=alpha_lag)
            if need_j:
                self._lu = [scipy.linalg.lu_factor(J[b]) for b in range(nb)]
            lu = self._lu
            assert lu is not None
            dq = np.stack([scipy.linalg.lu_solve(lu[b], -R[b].ravel()) for b in range(nb)])
            dq = dq.reshape(nb, n, nm)
            if not m.root.is_linear:
                dq = self._backtrack(q, dq, R, op, alpha_lag)
            q = q + dq
            if scale is None:
                scale = max(np.max(np.abs(q)), 1e-12)
            step = np.max(np.abs(dq)) / max(np.max(np.abs(q)), scale * 1e-3)
            res_norm = step
            if not np.all(np.isfinite(q)):
                raise FloatingPointError("harmonic balance diverged (non-finite response)")
            if step < tol:
                break
            if reuse_jacobian and it >= 6 and step > 1e-4:
                reuse_jacobian = False        # frozen Jacobian too far off: refresh
        else:
            if res_norm > 1e-6:
                raise RuntimeError(f"harmonic balance did not converge: step {res_norm:.2e}")
        qd, qdd = self.rates(q)
        return PeriodicResponse(self.psi, q, qd, qdd, it, res_norm, "harmonic_balance", alpha_lag)
