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
* :func:`time_march_periodic` — fourth-order Runge-Kutta integration in time with a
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


def _acceleration(model: RotorModel, q, qd, op, psi):
    out = model.kinematics_and_loads(q, qd, op, psi)
    rhs = out["Q"] - np.einsum("bij,bnj->bni", model.C, qd) - np.einsum("bij,bnj->bni", model.K, q)
    return np.linalg.solve(model.M[:, None], rhs[..., None])[..., 0]


def _march(model, op, y0, psi0, n_steps, record_every=None):
    """RK4 over ``n_steps`` steps of one revolution; ``y0`` (Nb, C, 2 nm) for C copies."""
    O = model.omega
    h = 2 * np.pi / (O * n_steps)
    nm = model.n_modes
    y = y0.copy()
    recs = []

    def f(y, psi):
        q, qd = y[..., :nm], y[..., nm:]
        psis = np.full(y.shape[1], psi)
        return np.concatenate([qd, _acceleration(model, q, qd, op, psis)], axis=-1)

    for s in range(n_steps):
        if record_every and s % record_every == 0:
            recs.append(y.copy())
        psi = psi0 + O * h * s
        k1 = f(y, psi)
        k2 = f(y + 0.5 * h * k1, psi + 0.5 * O * h)
        k3 = f(y + 0.5 * h * k2, psi + 0.5 * O * h)
        k4 = f(y + h * k3, psi + O * h)
        y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y, recs


def rk4_steps_per_sample(model: RotorModel, n_time: int, minimum: int = 4,
                         max_rate_step: float = 4.5) -> int:
    """RK4 steps per sample that keep the regularised Coulomb elements stable.

    Near zero rate ``mu tanh(qdot/s)`` is a damper of ``mu/s`` on the hinge coordinate,
    i.e. ``c = (mu/s) sum(shape^2)`` on the mass-normalised modes; explicit RK4 needs
    ``c dt`` below about 2.8 for a damper acting all the time. The stiff region is crossed
    in a few steps per revolution, so ``c dt <= 4.5`` is enough in practice (checked on the
    three friction kinds at the default scale); 4 steps per sample otherwise.
    """
    root = model.root
    c_max = 0.0
    for b, nl in root.items:
        if nl.kind == "coulomb":
            sh = root._shape(nl.dof)[b]
            c_max = max(c_max, nl.value / max(nl.smoothing, 1e-9) * float(np.sum(sh ** 2)))
    dt_sample = 2 * np.pi / model.omega / n_time
    return max(minimum, int(np.ceil(c_max * dt_sample / max_rate_step)))


def time_march_periodic(model: RotorModel, op: OperatingPoint, n_time: int | None = None,
                        steps_per_sample: int | None = None, y0=None, tol=1e-9, max_iter=20,
                        transient_revs: int = 0) -> PeriodicResponse:
    """Periodic response by RK4 time marching with Newton shooting on the initial state.

    ``transient_revs`` revolutions are marched first from ``y0`` (default: rest), then the
    shooting iteration finds the state that repeats after one revolution; its Jacobian
    (monodromy minus identity) comes from finite differences marched as a batch.
    Returns the orbit sampled on ``n_time`` azimuths (default: the model's grid).
    ``steps_per_sample`` (default: :func:`rk4_steps_per_sample`) RK4 steps per output sample.
    """
    n = n_time or model.options.n_time
    if steps_per_sample is None:
        # the stability estimate is a guide, not a bound: on divergence halve the step
        steps = rk4_steps_per_sample(model, n)
        for attempt in range(3):
            try:
                with np.errstate(over="ignore", invalid="ignore"):
                    return time_march_periodic(model, op, n, steps * 2 ** attempt, y0, tol,
                                               max_iter, transient_revs)
            except FloatingPointError:
                if attempt == 2:
                    raise
        raise AssertionError("unreachable: the last attempt returns or raises")
    n_steps = n * steps_per_sample
    nb, nm = model.nb, model.n_modes
    ns = 2 * nm
    y = np.zeros((nb, 1, ns)) if y0 is None else np.asarray(y0, float).reshape(nb, 1, ns)
    for _ in range(transient_revs):
        y, _ = _march(model, op, y, 0.0, n_steps)
    y = y[:, 0]
    eps_scale = 1e-6
    it = 0
    err = np.inf
    for _ in range(1, max_iter + 1):
        scale = np.maximum(np.abs(y), 1e-3 * (np.max(np.abs(y)) + 1e-6))
        eps = eps_scale * scale                                   # (Nb, ns)
        copies = np.repeat(y[:, None, :], ns + 1, axis=1)
        copies[:, 1:, :] += eps[:, None, :] * np.eye(ns)[None]
        end, _ = _march(model, op, copies, 0.0, n_steps)
        if not np.all(np.isfinite(end)):
            raise FloatingPointError("time marching diverged (RK4 step too large?)")
        r = end[:, 0] - y
        Jm = (end[:, 1:, :] - end[:, :1, :]) / eps[:, :, None]     # d end / d y0 (Nb, j, i)
        J = Jm.transpose(0, 2, 1) - np.eye(ns)[None]
        dy = np.linalg.solve(J, -r[..., None])[..., 0]
        y = y + dy
        err = np.max(np.abs(dy)) / max(np.max(np.abs(y)), 1e-12)
        if not np.all(np.isfinite(y)):
            raise FloatingPointError("time marching diverged")
        if err < tol:
            break
    _, recs = _march(model, op, y[:, None, :], 0.0, n_steps, record_every=steps_per_sample)
    Y = np.concatenate(recs, axis=1)                              # (Nb, N, ns)
    psi = 2 * np.pi * np.arange(n) / n
    q, qd = Y[..., :nm], Y[..., nm:]
    qdd = np.stack([_acceleration(model, q[:, i:i + 1], qd[:, i:i + 1], op, psi[i:i + 1])[:, 0]
                    for i in range(n)], axis=1)
    return PeriodicResponse(psi, q, qd, qdd, it, err, "time_marching")
