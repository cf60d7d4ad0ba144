"""Whole-rotor time marching: transients and dynamic (Pitt-Peters) inflow.

:func:`march_transient` marches the whole rotor from a state with controls that may change
in time (:func:`collective_step`) and, with ``ModelOptions.dynamic_inflow`` (or
``dynamic_inflow=True``), the three Pitt-Peters inflow states as ODE states,
``M dlambda/dt* + V L^-1 lambda = [C_T, C_c, C_s]``
(:func:`rotor_sim.inflow.pitt_peters_rate`, sources there), driven by the blades'
aerodynamic disc loads at every RK4 stage; the blades then couple through the inflow.
:func:`time_march_periodic_dynamic_inflow` shoots the periodic orbit of that coupled system
(the static Pitt-Peters trim, its static limit, as the start). Cost (SH-60 baseline,
mu = 0.3, 192 RK4 steps per revolution, one core): 10 revolutions take 2.8 s of CPU with
dynamic inflow, 1.9 s at frozen inflow through the same function and 1.4 s through the
blade-by-blade march of the shooting (10 revolutions are 2.3 s of flight); the periodic
orbit with dynamic inflow about 5 s (a whole-rotor difference Jacobian, 60 copies), against
0.7 s at fixed inflow.

The blade dynamics, the RK4 step rule and the shooting's Broyden update are those of the
periodic march at fixed inflow, :mod:`rotor_sim.time_march`.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import aerodynamics, inflow
from .response import PeriodicResponse
from .rotor_model import OperatingPoint, RotorModel
from .time_march import (
    FD_RELATIVE_STEP,
    REFRESH_CONTRACTION,
    ModalDynamics,
    broyden_update,
    rk4_steps_per_sample,
    state_floor,
)

#: inflow-state scale of the shooting finite differences (inflow ratio)
FD_INFLOW_FLOOR = 1e-4


def collective_step(op: OperatingPoint, delta_rad: float, t_start_s: float,
                    ramp_s: float) -> Callable:
    """A collective change of ``delta_rad`` from ``op.theta0``, a half-cosine ramp of
    ``ramp_s`` seconds from ``t_start_s`` (cyclic held): a ``controls`` of
    :func:`march_transient`.

    ``theta0(t) = theta0 + delta/2 (1 - cos(pi (t - t_start) / ramp))`` on the ramp; its rate
    and acceleration enter the commanded pitch rate (3/4-chord term) and the pitch inertia
    and apparent mass. Returns ``controls(t_s) -> (theta (3,), rate (3,), acceleration (3,))``.
    """
    if not ramp_s > 0:
        raise ValueError(f"ramp_s must be positive, not {ramp_s!r}")
    base = np.array([op.theta0, op.theta1c, op.theta1s], dtype=float)

    def controls(t_s: float):
        s = min(max((t_s - t_start_s) / ramp_s, 0.0), 1.0)
        on = 0.0 < s < 1.0
        w = np.pi / ramp_s
        theta = base + np.array([0.5 * delta_rad * (1 - np.cos(np.pi * s)), 0.0, 0.0])
        rate = np.array([0.5 * delta_rad * w * np.sin(np.pi * s) if on else 0.0, 0.0, 0.0])
        acc = np.array([0.5 * delta_rad * w * w * np.cos(np.pi * s) if on else 0.0, 0.0, 0.0])
        return theta, rate, acc

    return controls


@dataclass
class Transient:
    """A marched time history of the whole rotor (:func:`march_transient`).

    Samples every ``steps_per_sample`` RK4 steps from the start, the last one at the end.
    """

    t_s: np.ndarray           # (n,) time from the start (s)
    psi: np.ndarray           # (n,) blade-1 azimuth (rad), not wrapped
    q: np.ndarray             # (Nb, n, nm) modal coordinates
    qd: np.ndarray            # (Nb, n, nm) their rates (1/s)
    qdd: np.ndarray           # (Nb, n, nm) accelerations (1/s^2)
    inflow: np.ndarray        # (n, 3) induced inflow [lambda_0, lambda_c, lambda_s]
    inflow_rate: np.ndarray   # (n, 3) its rate d/dt (1/s); zero at frozen inflow
    disc_loads: np.ndarray    # (n, 3) aerodynamic [C_T, C_c, C_s] (:func:`disc_loads`)
    controls: np.ndarray      # (n, 3) [theta0, theta1c, theta1s] (rad)
    dynamic_inflow: bool      # the inflow was marched (else held at op.inflow)
    samples_per_rev: int      # output samples per revolution

    @property
    def state(self) -> np.ndarray:
        """The state ``(Nb, 2 nm)`` at the end: ``y0`` of a continuing :func:`march_transient`."""
        return np.concatenate([self.q[:, -1], self.qd[:, -1]], axis=-1)

    def operating_point(self, op: OperatingPoint, samples=slice(None)) -> OperatingPoint:
        """``op`` with the marched inflow ``(3, n)`` and controls of ``samples``: the
        operating point of :class:`~rotor_sim.loads.ForceSummation` on these samples (the
        controls of the first sample; exact while they are held)."""
        th = self.controls[samples]
        return dataclasses.replace(op, inflow=self.inflow[samples].T.copy(),
                                   theta0=float(th[0, 0]), theta1c=float(th[0, 1]),
                                   theta1s=float(th[0, 2]))

    def revolution(self, k: int) -> tuple[PeriodicResponse, slice]:
        """Whole revolution ``k`` from the start (0-based; negative from the end) as a
        :class:`PeriodicResponse` (``psi`` from 0) and the slice of its samples."""
        n = self.samples_per_rev
        n_revs = (self.t_s.size - 1) // n
        if n_revs < 1:
            raise ValueError("the transient holds no whole revolution")
        k = k % n_revs
        sl = slice(k * n, (k + 1) * n)
        psi = self.psi[sl] - self.psi[sl.start]
        return PeriodicResponse(psi, self.q[:, sl], self.qd[:, sl], self.qdd[:, sl], 0, np.nan,
                                "time_marching"), sl


class _RotorDynamics(ModalDynamics):
    """First-order form of the whole rotor with its inflow: per copy ``z = (y of every blade
    (Nb 2 nm), lambda (3))``; the blades couple through the inflow.

    The disc loads of the inflow equation are the aerodynamic lift of every station (with the
    apparent mass of the elastic acceleration, as :meth:`ForceSummation.hub_means` sums
    them), so the acceleration comes first, then the loads, then the inflow rate: no
    algebraic loop.
    """

    def __init__(self, model: RotorModel, op: OperatingPoint, dynamic: bool,
                 controls: Callable | None = None):
        if model.nb != model.blades_total:
            raise ValueError("the rotor's inflow needs every blade: a blade subset "
                             f"({model.nb} of {model.blades_total}) cannot be marched")
        if dynamic and model.options.inflow != "pitt_peters":
            raise ValueError("dynamic inflow is the Pitt-Peters model: the rotor's inflow must "
                             f"be 'pitt_peters' (its static limit), not {model.options.inflow!r}")
        super().__init__(model, op)
        self.dynamic, self.controls = dynamic, controls
        rho = op.density_kg_m3
        m_ww, m_wp, _ = aerodynamics.apparent_mass_coefficients(
            model.chord[:, None], rho, model.ac_offset(azimuth_axis=False))
        w = model.aero_w
        # station sums of the elastic apparent-mass lift per unit q'': (Nb, nm) each
        am = (w * m_ww)[..., None] * model.phi_w + (w * m_wp)[..., None] * model.phi_p
        # station and modal weights of (lift, lift x r): (Nb, S, 2) and (Nb, nm, 2)
        self._lift_w = np.ascontiguousarray(np.stack([np.ones_like(model.r), model.r], -1))
        self._am_w = np.ascontiguousarray(np.stack([am.sum(axis=1),
                                                    (am * model.r[..., None]).sum(axis=1)], -1))
        R = model.radius
        self._norm = rho * np.pi * R * R * (model.omega * R) ** 2
        self.n_y = model.nb * 2 * self.nm

    def split(self, z):
        """``z (C, n)`` -> ``y (Nb, C, 2 nm)``, ``lambda (C, 3)``."""
        c = z.shape[0]
        y = z[:, :self.n_y].reshape(c, self.model.nb, 2 * self.nm).transpose(1, 0, 2)
        return y, z[:, self.n_y:]

    def join(self, y, lam):
        """Inverse of :meth:`split`."""
        return np.concatenate([y.transpose(1, 0, 2).reshape(y.shape[1], -1), lam], axis=1)

    def op_at(self, t_s: float, lam):
        """The operating point at time ``t_s`` with the inflow ``lam (C, 3)`` of each copy."""
        op = self.op
        if self.controls is None:
            return dataclasses.replace(op, inflow=lam.T)
        th, rate, acc = self.controls(t_s)
        return dataclasses.replace(op, inflow=lam.T, theta0=float(th[0]),
                                   theta1c=float(th[1]), theta1s=float(th[2]),
                                   control_rates=tuple(map(float, rate)),
                                   control_accelerations=tuple(map(float, acc)))

    def evaluate(self, z, t_s: float, psi0: float = 0.0):
        """``(z', disc loads (C, 3), qdd (Nb, C, nm))`` at time ``t_s`` (blade-1 azimuth
        ``psi0 + Omega t_s``)."""
        nm = self.nm
        y, lam = self.split(z)
        q, qd = y[..., :nm], y[..., nm:]
        psi = np.full(z.shape[0], psi0 + self.model.omega * t_s)
        out = self.model.kinematics_and_loads(q, qd, self.op_at(t_s, lam), psi)
        qdd = out["Q"] @ self._m_inv_t - y @ self._a_t
        loads = self.disc_loads(out, qdd)
        if self.dynamic:
            lam_dot = self.model.omega * inflow.pitt_peters_rate(lam, self.op.mu_x,
                                                                 self.op.mu_z, loads)
        else:
            lam_dot = np.zeros_like(lam)
        return self.join(np.concatenate([qd, qdd], axis=-1), lam_dot), loads, qdd

    def disc_loads(self, out, qdd):
        """Aerodynamic ``[C_T, C_c, C_s]`` per copy ``(C, 3)`` of the evaluation ``out``
        (:meth:`RotorModel.kinematics_and_loads`) at the accelerations ``qdd``."""
        fz = out["airload"][..., 1]                                      # (Nb, C, S)
        lift = fz @ self._lift_w - qdd @ self._am_w                      # (Nb, C, 2)
        psik = out["psi_blade"]
        R = self.model.radius
        lr = lift[..., 1] / R
        return np.stack([lift[..., 0].sum(0), (lr * np.cos(psik)).sum(0),
                         (lr * np.sin(psik)).sum(0)], axis=-1) / self._norm


def _march_rotor(f: _RotorDynamics, z0, n_steps: int, h: float, t0: float = 0.0,
                 record_every: int = 0, psi0: float = 0.0):
    """RK4 of the whole rotor, ``z0 (C, n)``, ``n_steps`` steps of ``h`` seconds from ``t0``.

    With ``record_every``: copy 0's state, rate, disc loads and qdd (first RK4 stage, no
    extra evaluation) every ``record_every`` steps and at the end (one evaluation). Returns
    ``(end state, records or None)``.
    """
    z = z0
    rec: list = []
    for s in range(n_steps):
        t = t0 + s * h
        k1, loads, qdd = f.evaluate(z, t, psi0)
        if record_every and s % record_every == 0:
            rec.append((t, z[0], k1[0], loads[0], qdd[:, 0]))
        k2 = f.evaluate(z + (0.5 * h) * k1, t + 0.5 * h, psi0)[0]
        k3 = f.evaluate(z + (0.5 * h) * k2, t + 0.5 * h, psi0)[0]
        k4 = f.evaluate(z + h * k3, t + h, psi0)[0]
        z = z + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    if not np.all(np.isfinite(z)):
        raise FloatingPointError("time marching diverged (RK4 step too large?)")
    if not record_every:
        return z, None
    t = t0 + n_steps * h
    k1, loads, qdd = f.evaluate(z, t, psi0)
    rec.append((t, z[0], k1[0], loads[0], qdd[:, 0]))
    return z, rec


def march_transient(model: RotorModel, op: OperatingPoint, y0=None, *, n_revs: float = 1.0,
                    inflow0=None, controls: Callable | None = None,
                    dynamic_inflow: bool | None = None, n_time: int | None = None,
                    steps_per_sample: int | None = None, t0_s: float = 0.0) -> Transient:
    """March the whole rotor in time (RK4) from a state, with controls that may change in
    time and, optionally, dynamic Pitt-Peters inflow.

    The blades couple through the inflow: with ``dynamic_inflow`` the three inflow states
    obey ``M dlambda/dt* + V L^-1 lambda = [C_T, C_c, C_s]`` (:func:`~rotor_sim.inflow.
    pitt_peters_rate`, ``t* = Omega t``), the loads being the aerodynamic disc loads of the
    blades at each RK4 stage; without, the inflow is held at ``inflow0``.

    Parameters
    ----------
    model : RotorModel
        The whole rotor (every blade: its loads drive the inflow).
    op : OperatingPoint
        Flight condition (``mu_x``, ``mu_z``, density) and the controls at the start;
        ``op.inflow`` is the default ``inflow0``.
    y0 : array_like, shape (Nb, 2 nm), optional
        State ``(q, q')`` of every blade at the start (default: rest), e.g.
        :func:`initial_state` of a periodic orbit or :attr:`Transient.state`.
    n_revs : float
        Duration in rotor revolutions (rounded to whole output samples).
    inflow0 : array_like, shape (3,), optional
        Inflow ``[lambda_0, lambda_c, lambda_s]`` at the start (default ``op.inflow``).
    controls : callable, optional
        ``controls(t_s) -> (theta (3,), rate (3,), acceleration (3,))`` of
        ``(theta0, theta1c, theta1s)`` in rad, rad/s, rad/s^2, e.g. :func:`collective_step`
        (default: ``op``'s controls, held).
    dynamic_inflow : bool, optional
        March the inflow states (default: ``model.options.dynamic_inflow``).
    n_time : int, optional
        Output samples per revolution (default: the model's grid).
    steps_per_sample : int, optional
        RK4 steps per output sample (default: :func:`rk4_steps_per_sample`).
    t0_s : float
        Time of the start (s); blade 1 is at azimuth ``Omega t0_s`` and ``controls`` are
        called with the absolute time.

    Returns
    -------
    Transient
        Samples at ``t0_s + k dt`` including both ends.
    """
    dyn = model.options.dynamic_inflow if dynamic_inflow is None else bool(dynamic_inflow)
    n = n_time or model.options.n_time
    sps = steps_per_sample or rk4_steps_per_sample(model, n)
    n_samples = int(round(n_revs * n))
    if n_samples < 1:
        raise ValueError(f"n_revs must span at least one output sample, not {n_revs!r}")
    nb, ns = model.nb, 2 * model.n_modes
    y = np.zeros((nb, ns)) if y0 is None else np.array(y0, float).reshape(nb, ns)
    lam = np.array(op.inflow if inflow0 is None else inflow0, dtype=float).reshape(3)
    f = _RotorDynamics(model, op, dyn, controls)
    h = 2 * np.pi / (model.omega * n * sps)
    with np.errstate(over="ignore", invalid="ignore"):
        _, rec = _march_rotor(f, f.join(y[:, None, :], lam[None]), n_samples * sps, h,
                              t0=t0_s, record_every=sps)
    t = np.array([r[0] for r in rec])
    z = np.stack([r[1] for r in rec])
    dz = np.stack([r[2] for r in rec])
    yy, lam_h = f.split(z)
    _, lam_dot = f.split(dz)
    nm = model.n_modes
    if controls is None:
        ctrl = np.tile([op.theta0, op.theta1c, op.theta1s], (t.size, 1))
    else:
        ctrl = np.stack([controls(ti)[0] for ti in t])
    return Transient(t_s=t, psi=model.omega * t, q=yy[..., :nm].copy(), qd=yy[..., nm:].copy(),
                     qdd=np.stack([r[4] for r in rec], axis=1), inflow=lam_h.copy(),
                     inflow_rate=lam_dot.copy(), disc_loads=np.stack([r[3] for r in rec]),
                     controls=ctrl, dynamic_inflow=dyn, samples_per_rev=n)


def time_march_periodic_dynamic_inflow(model: RotorModel, op: OperatingPoint, y0=None,
                                       n_time: int | None = None,
                                       steps_per_sample: int | None = None, tol=1e-9,
                                       max_iter=20) -> tuple[PeriodicResponse, OperatingPoint]:
    """Periodic response with dynamic Pitt-Peters inflow: RK4 of the whole rotor and its
    three inflow states (:func:`march_transient`), Newton shooting on the state of every
    blade and the inflow at psi = 0.

    The blades couple through the inflow, so the shooting Jacobian is the whole rotor's,
    ``(Nb 2 nm + 3)`` square: forward differences once (all perturbed copies marched as one
    batch), Broyden updates after, differences again when the residual stops contracting
    (as :func:`time_march_periodic`, which shoots each blade alone at fixed inflow).

    Parameters
    ----------
    model, op : RotorModel, OperatingPoint
        The whole rotor and its fixed controls; ``op.inflow`` starts the inflow states (e.g.
        the static Pitt-Peters trim inflow, the dynamic model's static limit).
    y0 : array_like, shape (Nb, 2 nm), optional
        Initial guess of the blades' state at psi = 0 (default: rest), e.g.
        :func:`initial_state` of the harmonic-balance orbit.
    n_time, steps_per_sample : int, optional
        Output samples per revolution and RK4 steps per sample (defaults as
        :func:`time_march_periodic`).
    tol : float
        Convergence: the Newton step's largest component relative to the largest of the
        blade states, and of the inflow states, both.
    max_iter : int
        Shooting iterations at most; the last iterate's orbit is returned either way.

    Returns
    -------
    response : PeriodicResponse
        The blades' orbit on ``n_time`` azimuths (``iterations``, ``residual`` as
        :func:`time_march_periodic`).
    op : OperatingPoint
        ``op`` with the orbit's inflow ``(3, n_time)``, one state per azimuth: the
        operating point of :class:`~rotor_sim.loads.ForceSummation` on ``response``.
    """
    n = n_time or model.options.n_time
    sps = steps_per_sample or rk4_steps_per_sample(model, n)
    nb, ns = model.nb, 2 * model.n_modes
    f = _RotorDynamics(model, op, True)
    h = 2 * np.pi / (model.omega * n * sps)
    y = np.zeros((nb, ns)) if y0 is None else np.array(y0, float).reshape(nb, ns)
    z = f.join(y[:, None, :], np.asarray(op.inflow, float).reshape(1, 3))[0]
    floor = f.join(state_floor(model)[:, None, :], np.full((1, 3), FD_INFLOW_FLOOR))[0]
    n_z = z.size
    ny = f.n_y

    def relative(dz, z):
        return max(float(np.max(np.abs(dz[:ny])) / max(np.max(np.abs(z[:ny])), 1e-12)),
                   float(np.max(np.abs(dz[ny:])) / max(np.max(np.abs(z[ny:])), 1e-12)))

    J = r_prev = dz = None
    it, err, rec = 0, np.inf, None
    with np.errstate(over="ignore", invalid="ignore"):
        for it in range(1, max_iter + 1):   # noqa: B007 - the count is reported after
            if J is None:
                eps = FD_RELATIVE_STEP * np.maximum(np.abs(z), floor)
                copies = np.repeat(z[None], n_z + 1, axis=0)
                copies[1:] += np.diag(eps)
                end, rec = _march_rotor(f, copies, n * sps, h, record_every=sps)
                J = ((end[1:] - end[:1]) / eps[:, None]).T - np.eye(n_z)
                r = end[0] - z
            else:
                end, rec = _march_rotor(f, z[None], n * sps, h, record_every=sps)
                r = end[0] - z
                assert dz is not None and r_prev is not None     # set by the last iteration
                J = broyden_update(J[None], dz[None], (r - r_prev)[None], floor[None])[0]
            dz = np.linalg.solve(J, -r)
            if not np.all(np.isfinite(dz)):
                raise FloatingPointError("time marching diverged (non-finite shooting step)")
            err = relative(dz, z)
            if err < tol:
                break
            if r_prev is not None and np.max(np.abs(r)) > REFRESH_CONTRACTION * np.max(
                    np.abs(r_prev)):
                J = None
            r_prev = r
            z = z + dz
        else:
            _, rec = _march_rotor(f, z[None], n * sps, h, record_every=sps)
    zz = np.stack([rr[1] for rr in rec[:n]])
    dzz = np.stack([rr[2] for rr in rec[:n]])
    yy, lam = f.split(zz)
    nm = model.n_modes
    psi = 2 * np.pi * np.arange(n) / n
    resp = PeriodicResponse(psi, yy[..., :nm].copy(), yy[..., nm:].copy(),
                            f.split(dzz)[0][..., nm:].copy(), it, err, "time_marching")
    return resp, dataclasses.replace(op, inflow=lam.T.copy())
