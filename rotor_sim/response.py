"""Periodic blade response: harmonic balance and time marching (two independent methods).

The modal equations of every blade,

    M q'' + C q' + K q = Q(psi, q, q')          (M includes the apparent mass)

are solved for the steady periodic response at a fixed control setting and inflow.

* :class:`HarmonicBalance` — trigonometric collocation (Fourier pseudo-spectral) on
  ``n_time`` equally spaced azimuths per revolution: derivatives by the exact spectral
  differentiation matrices, the nonlinear residual by Newton's method with the analytic
  Jacobian. Blades are independent at fixed inflow, so the Newton systems are solved as a
  batch of per-blade dense systems. The factorisation is refreshed only when the chord
  steps it gives contract too slowly to pay for it, and reused across the solves of a
  trim; :meth:`HarmonicBalance.solve_linear` gives the trim its linearised rotor.
* :func:`rotor_sim.time_march.time_march_periodic` — fourth-order Runge-Kutta in time with a
  shooting (Newton) iteration on the initial state until one revolution maps the state
  onto itself. It shares only the equations of motion with the harmonic balance, so the
  two cross-check each other; it is the method for non-smooth root elements (freeplay,
  friction).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgetrf as getrf
from scipy.linalg.lapack import dgetrs as getrs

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


def _linear_jacobian(model: RotorModel, D1, D2):
    """The state-independent part of the collocation Jacobian, ``(Nb, N, nm, N, nm)``:
    ``D2 (x) M + D1 (x) C + I (x) K``. It depends on the model and the grid only, so it is
    kept on the model (read-only), shared by every solver of that model."""
    n = D1.shape[0]
    cache = model.__dict__.setdefault("_hb_linear_jacobian", {})
    if n not in cache:
        J = np.multiply(D2[None, :, None, :, None], model.M[:, None, :, None, :])
        J += D1[None, :, None, :, None] * model.C[:, None, :, None, :]
        idx = np.arange(n)
        J[:, idx, :, idx, :] += model.K[None]
        J.flags.writeable = False
        cache[n] = J
    return cache[n]


#: a Jacobian and its factorisation cost about this many chord-Newton steps (residual +
#: back substitution; measured: 7 ms against 1 ms for the SH-60 model)
CHORD_STEPS_PER_JACOBIAN = 6
#: damped Newton (non-smooth root elements): steps below this fraction of the response are
#: not backtracked (there the residual norm is rounding noise, and the element linear)
BACKTRACK_MIN_STEP = 1e-7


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
        n, nm = self.n, model.n_modes
        self._mck_t = [np.ascontiguousarray(A.transpose(0, 2, 1)) for A in (model.M, model.C,
                                                                              model.K)]
        self._d1_5 = self.D1[None, :, None, :, None]
        self._diag = np.arange(n)
        self._nm = nm
        # two Jacobian buffers, used in turn: the LU factors live in the one last factorised
        # (allocating 4 x 0.9 MB per Jacobian cost more than filling it); made when needed
        self._jbuf: list = []
        self._jbuf_next = 0
        #: residual evaluations and Jacobian factorisations so far (cost accounting)
        self.residuals = 0
        self.jacobians = 0

    @property
    def _j_linear(self):
        """The state-independent part of the Jacobian, ``D2 (x) M + D1 (x) C + I (x) K``
        ``(Nb, N, nm, N, nm)`` (built on first use, kept on the model)."""
        return _linear_jacobian(self.model, self.D1, self.D2)

    def rates(self, q):
        return self.D1 @ q, self.D2 @ q

    def _alpha_lag(self, q, qd, op):
        """Leishman-Beddoes circulatory lag for the current iterate (None if quasi-steady)."""
        m = self.model
        if m.options.aero != "leishman_beddoes":
            return None
        kin = m.kinematics_and_loads(q, qd, op, self.psi)
        chord = m.chord[:, None, None]
        alpha = angle_of_attack(kin["u_t"], kin["u_p"], kin["theta"], kin["theta_dot"], chord,
                                m.ac_offset())
        speed = np.sqrt(kin["u_t"] ** 2 + kin["u_p"] ** 2)
        dt = 2 * np.pi / (m.omega * self.n)
        # unwrap along azimuth so the recursion sees increments, not 180 deg jumps
        return leishman_beddoes_lag(np.unwrap(alpha, axis=1, period=np.pi), speed, chord, dt,
                                    speed / m.rotor.speed_of_sound_m_s)

    def residual(self, q, op: OperatingPoint, jacobian=False, alpha_lag=None):
        """Collocation residual ``(Nb, N, nm)`` of the modal equations at ``q``; with
        ``jacobian=True`` also its Jacobian ``(Nb, N nm, N nm)`` (else ``None``)."""
        return self._residual(q, op, jacobian, alpha_lag, None)

    def _residual_into_buffer(self, q, op, alpha_lag):
        """:meth:`residual` with the Jacobian written into the buffer not holding the LU."""
        if not self._jbuf:
            self._jbuf = [np.empty_like(self._j_linear) for _ in range(2)]
        buf = self._jbuf[self._jbuf_next]
        self._jbuf_next = 1 - self._jbuf_next
        return self._residual(q, op, True, alpha_lag, buf)

    def _residual(self, q, op, jacobian, alpha_lag, out):
        m = self.model
        self.residuals += 1
        qd, qdd = self.rates(q)
        Mt, Ct, Kt = self._mck_t
        lin = qdd @ Mt + qd @ Ct + q @ Kt
        if not jacobian:
            return lin - m.generalised_forces(q, qd, op, self.psi, alpha_lag=alpha_lag), None
        Q, dQ_dq, dQ_dqd = m.generalised_forces(q, qd, op, self.psi, jacobian=True,
                                                alpha_lag=alpha_lag)
        nb, n, nm = q.shape
        # J = D2 (x) M + D1 (x) (C - dQ/dqdot) + I (x) (K - dQ/dq), blocks [n, :, k, :]
        J = np.multiply(self._d1_5, dQ_dqd[:, :, :, None, :], out=out)
        np.subtract(self._j_linear, J, out=J)
        idx = self._diag
        J[:, idx, :, idx, :] -= dQ_dq.transpose(1, 0, 2, 3)
        return lin - Q, J.reshape(nb, n * nm, n * nm)

    def factorise(self, J):
        """LU factorisation of the per-blade Jacobian blocks ``(Nb, N nm, N nm)`` (kept for
        the chord-Newton iterations and :meth:`solve_linear`; ``J`` is overwritten).

        LAPACK factorises the transpose in place (a C-ordered block is the Fortran-ordered
        transpose: no copy); :meth:`solve_linear` solves with the transposed factors.
        """
        lus = []
        for b in range(J.shape[0]):
            lu, piv, info = getrf(J[b].T, overwrite_a=True)
            if info < 0:
                raise ValueError(f"illegal argument {-info} to LAPACK getrf")
            lus.append((lu, piv))
        self._lu = lus

    def solve_linear(self, rhs):
        """``J^-1 rhs`` with the last factorised Jacobian; ``rhs`` ``(Nb, N, nm[, k])``."""
        if self._lu is None:
            raise RuntimeError("no factorised Jacobian yet (solve first)")
        nb = rhs.shape[0]
        flat = rhs.reshape(nb, self.n * self._nm, -1)
        out = np.stack([getrs(lu, piv, flat[b], trans=1)[0] for b, (lu, piv) in
                        enumerate(self._lu)])
        return out.reshape(rhs.shape)

    def _backtrack(self, q, dq, R, op, alpha_lag, max_halvings=8):
        """Damped Newton step for non-smooth root elements (freeplay, friction): halve the
        step, per blade, until the residual norm no longer grows.

        Returns the step and the residual at ``q + step`` (the next iteration's residual;
        ``None`` when the last trial was rejected).
        """
        norm = lambda a: np.sqrt(np.sum(a ** 2, axis=(1, 2)))          # noqa: E731
        r0 = norm(R)
        fac = np.ones(q.shape[0])
        # a blade whose step is far below the response is converged to within the rounding
        # of its residual (whose norm is then noise): its step is taken as it is
        scale = max(float(np.max(np.abs(q))), 1e-300)
        small = np.max(np.abs(dq), axis=(1, 2)) < BACKTRACK_MIN_STEP * scale
        R1 = None
        for _ in range(max_halvings):
            R1, _ = self.residual(q + fac[:, None, None] * dq, op, alpha_lag=alpha_lag)
            worse = (norm(R1) > r0) & ~small
            if not worse.any():
                break
            fac = np.where(worse, 0.5 * fac, fac)
        else:
            R1 = None             # the last halving was not evaluated

        return fac[:, None, None] * dq, R1

    def solve(self, op: OperatingPoint, q0=None, tol=1e-10, max_iter=40, reuse_jacobian=False):
        """Periodic response at ``op``; ``q0`` warm start.

        Newton's method with a lazily refreshed Jacobian (chord Newton): after a fresh
        Jacobian the factorisation is kept while the chord steps contract fast enough to
        converge within :data:`CHORD_STEPS_PER_JACOBIAN` more steps (a Jacobian and its LU
        cost about that many residuals), and refreshed otherwise, and after every damped
        step (non-smooth root elements). ``reuse_jacobian``: start from the factorisation
        of the previous solve (trim iterations) instead of a fresh one. Should that not
        converge in ``max_iter`` steps, the solve starts again from ``q0`` with a fresh
        Jacobian every step (plain damped Newton).
        """
        try:
            return self._solve(op, q0, tol, max_iter, reuse_jacobian, newton=False)
        except RuntimeError:
            return self._solve(op, q0, tol, max_iter, False, newton=True)

    def _solve(self, op, q0, tol, max_iter, reuse_jacobian, newton):
        m = self.model
        nb, n, nm = m.nb, self.n, m.n_modes
        q = np.zeros((nb, n, nm)) if q0 is None else np.array(q0, dtype=float)
        scale = None
        alpha_lag = None
        it = 0
        res_norm = np.inf
        need_j = not (reuse_jacobian and self._lu is not None)
        ref_step, chord_steps = None, 0      # step of the last fresh Jacobian, chord steps since
        R_next = None                        # residual at the new iterate, when known
        for it in range(1, max_iter + 1):   # noqa: B007 - the count is reported after
            if m.options.aero == "leishman_beddoes":
                qd, _ = self.rates(q)
                alpha_lag = self._alpha_lag(q, qd, op)
            if need_j:
                R, J = self._residual_into_buffer(q, op, alpha_lag)
                self.factorise(J)
                self.jacobians += 1
            elif R_next is not None:
                R = R_next
            else:
                R, _ = self.residual(q, op, alpha_lag=alpha_lag)
            dq = self.solve_linear(-R)
            damped = False
            if not m.root.is_linear:
                full = dq
                dq, R_next = self._backtrack(q, dq, R, op, alpha_lag)
                damped = dq is not full and bool(np.any(np.abs(dq) < np.abs(full)))
                if alpha_lag is not None:
                    R_next = None              # the lag moves with the iterate
            q = q + dq
            if scale is None:
                scale = max(np.max(np.abs(q)), 1e-12)
            step = np.max(np.abs(dq)) / max(np.max(np.abs(q)), scale * 1e-3)
            res_norm = step
            if not np.all(np.isfinite(q)):
                raise FloatingPointError("harmonic balance diverged (non-finite response)")
            if step < tol:
                break
            if newton or damped:
                need_j = True
                continue
            if need_j or ref_step is None:
                ref_step, chord_steps = step, 0
                need_j = False
                continue
            chord_steps += 1
            rate = (step / ref_step) ** (1.0 / chord_steps) if ref_step > 0 else 1.0
            # steps still needed at the observed contraction rate; a refresh pays when more
            # than a Jacobian's worth
            need_j = bool(rate >= 0.9 or np.log(tol / step) / np.log(rate)
                          > CHORD_STEPS_PER_JACOBIAN)
        else:
            if res_norm > 1e-6:
                raise RuntimeError(f"harmonic balance did not converge: step {res_norm:.2e}")
        qd, qdd = self.rates(q)
        return PeriodicResponse(self.psi, q, qd, qdd, it, res_norm, "harmonic_balance", alpha_lag)
