"""Periodic blade response by time marching: RK4 with Newton shooting on the initial state.

The second, independent method next to :class:`~rotor_sim.response.HarmonicBalance`: it
shares only the equations of motion (:meth:`RotorModel.generalised_forces`) with it, so
the two cross-check each other; it is the method for non-smooth root elements (freeplay,
friction).

The shooting iteration solves ``F(y) = Phi(y) - y = 0`` for the state ``y = (q, q')`` of
every blade at psi = 0, ``Phi`` being one revolution of RK4. Blades are independent at fixed
inflow, so each has its own ``2 nm`` x ``2 nm`` Jacobian ``dF/dy``. The first comes from
forward differences marched as one batch with the unperturbed state (copy 0); later
iterations update it by Broyden's rank-one formula from the one march each iteration needs
anyway, and refresh it by differences only when the residual stops contracting. A march of
one copy costs about a quarter of the batch of ``2 nm + 1``.

A guess from the harmonic balance (:func:`initial_state`) only shortens the iteration
(3 revolutions instead of ~7 from rest at the baseline): the converged orbit is the RK4
fixed point whatever the start, and differs from the harmonic-balance orbit by the two
discretisations (~1e-4 of the response), not by the shooting tolerance.

Transients (controls changing in time) and the periodic orbit with dynamic inflow march the
whole rotor with these dynamics: :mod:`rotor_sim.transient_march`.
"""
from __future__ import annotations

import numpy as np

from .response import PeriodicResponse
from .rotor_model import OperatingPoint, RotorModel

#: finite-difference step relative to the state component's scale
FD_RELATIVE_STEP = 1e-6
#: smallest state scale, relative to the largest component of the same kind (q or q')
FD_RELATIVE_FLOOR = 1e-3
#: absolute floor of the state scale: a tip deflection of 1 mm (bending modes) or a tip
#: twist of 1 mrad (torsion modes), and the rate of a free oscillation of that amplitude
FD_TIP_DEFLECTION_FLOOR_M = 1e-3
FD_TIP_TWIST_FLOOR_RAD = 1e-3
#: a Broyden-updated Jacobian is replaced by differences when the residual contracts by
#: less than this factor per iteration
REFRESH_CONTRACTION = 0.25


def initial_state(response: PeriodicResponse) -> np.ndarray:
    """Shooting initial guess ``(Nb, 2 nm)`` from a periodic response: ``(q, q')`` at psi = 0.

    Typically the harmonic-balance orbit at the same operating point (a warm start of
    :func:`time_march_periodic`).
    """
    if abs(float(response.psi[0])) > 1e-12:
        raise ValueError("the response grid must start at psi = 0")
    return np.concatenate([response.q[:, 0], response.qd[:, 0]], axis=-1)


def state_floor(model: RotorModel) -> np.ndarray:
    """Absolute scale ``(Nb, 2 nm)`` of every state component (modal units, and 1/s for rates).

    Mass-normalised modal coordinates have no natural size, so the floor is the modal
    amplitude of a tip deflection of :data:`FD_TIP_DEFLECTION_FLOOR_M` (flap and lag modes)
    or a tip twist of :data:`FD_TIP_TWIST_FLOOR_RAD` (torsion modes); its rate, the rate of a
    free oscillation of that amplitude at the mode's frequency. Far below any response of
    interest, far above the rounding of a state of order one.
    """
    kinds = np.array(model.kinds)
    bending = np.maximum(np.abs(model.tip["w"]), np.abs(model.tip["v"]))     # m per unit q
    twist = np.abs(model.tip["phi"])                                          # rad per unit q
    q_floor = np.where(kinds == "torsion", FD_TIP_TWIST_FLOOR_RAD / np.maximum(twist, 1e-12),
                       FD_TIP_DEFLECTION_FLOOR_M / np.maximum(bending, 1e-12))
    return np.concatenate([q_floor, model.freq * q_floor], axis=-1)


def finite_difference_steps(y: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """Forward-difference steps ``(Nb, 2 nm)`` of the shooting Jacobian at the state ``y``.

    ``FD_RELATIVE_STEP`` times the largest of the component's own size, a fraction
    :data:`FD_RELATIVE_FLOOR` of the largest component of its kind (displacements and rates
    apart: their units differ) and the absolute ``floor`` (:func:`state_floor`). Without the
    absolute floor a start at rest gives steps of ~1e-15, and a Jacobian of rounding noise.
    """
    nm = y.shape[-1] // 2
    kind_max = np.concatenate([np.full(nm, np.max(np.abs(y[:, :nm]))),
                               np.full(nm, np.max(np.abs(y[:, nm:])))])
    return FD_RELATIVE_STEP * np.maximum(np.maximum(np.abs(y), FD_RELATIVE_FLOOR * kind_max),
                                         floor)


class ModalDynamics:
    """First-order form ``y' = f(y, psi)`` of the modal equations, ``y = (q, q')``."""

    def __init__(self, model: RotorModel, op: OperatingPoint):
        self.model, self.op = model, op
        self.nm = model.n_modes
        # M (with the apparent mass) is constant: invert once, not a solve per stage
        m_inv = np.linalg.inv(model.M)                                  # (Nb, nm, nm)
        self._m_inv_t = m_inv.transpose(0, 2, 1).copy()
        kc = np.concatenate([model.K, model.C], axis=-1)                # (Nb, nm, 2 nm)
        self._a_t = (m_inv @ kc).transpose(0, 2, 1).copy()              # (Nb, 2 nm, nm)

    def __call__(self, y, psi):
        """``y`` (Nb, C, 2 nm) at blade-1 azimuths ``psi`` (C,); returns ``y'``."""
        nm = self.nm
        q, qd = y[..., :nm], y[..., nm:]
        Q = self.model.generalised_forces(q, qd, self.op, psi)
        qdd = Q @ self._m_inv_t - y @ self._a_t        # M^-1 (Q - K q - C q')
        return np.concatenate([qd, qdd], axis=-1)


def _march(f: ModalDynamics, y0, n_steps: int, record_every: int = 0):
    """RK4 over one revolution in ``n_steps`` steps from psi = 0; ``y0`` (Nb, C, 2 nm).

    With ``record_every`` the state of copy 0 and its derivative (from the first RK4 stage,
    no extra evaluation) are kept every ``record_every`` steps. Returns
    ``(end state, recorded states (Nb, n, 2 nm), recorded derivatives)``.
    """
    O = f.model.omega
    h = 2 * np.pi / (O * n_steps)
    copies = y0.shape[1]
    half = np.arange(2 * n_steps + 1) * (0.5 * O * h)            # azimuth every half step
    psis = [np.full(copies, p) for p in half]
    y = y0
    rec_y, rec_f = [], []
    for s in range(n_steps):
        k1 = f(y, psis[2 * s])
        if record_every and s % record_every == 0:
            rec_y.append(y[:, 0])
            rec_f.append(k1[:, 0])
        k2 = f(y + (0.5 * h) * k1, psis[2 * s + 1])
        k3 = f(y + (0.5 * h) * k2, psis[2 * s + 1])
        k4 = f(y + h * k3, psis[2 * s + 2])
        y = y + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    if not record_every:
        return y, None, None
    return y, np.stack(rec_y, axis=1), np.stack(rec_f, axis=1)


def _jacobian_march(f: ModalDynamics, y, eps, n_steps: int, record_every: int):
    """One revolution of ``y`` and of its ``2 nm`` perturbed copies marched as one batch.

    Returns the end state ``(Nb, 2 nm)``, the shooting Jacobian ``d(Phi(y) - y)/dy``
    ``(Nb, 2 nm, 2 nm)`` and the records of the unperturbed copy.
    """
    ns = y.shape[-1]
    copies = np.repeat(y[:, None, :], ns + 1, axis=1)
    copies[:, 1:, :] += eps[:, None, :] * np.eye(ns)[None]
    end, rec_y, rec_f = _march(f, copies, n_steps, record_every)
    if not np.all(np.isfinite(end)):
        raise FloatingPointError("time marching diverged (RK4 step too large?)")
    jac_t = (end[:, 1:, :] - end[:, :1, :]) / eps[:, :, None]    # d end_i / d y_j as [b, j, i]
    return end[:, 0], jac_t.transpose(0, 2, 1) - np.eye(ns)[None], rec_y, rec_f


#: RK4's stability limit on the negative real axis, ``|h lambda|`` (2.785)
RK4_REAL_STABILITY_LIMIT = 2.785


def rk4_steps_per_sample(model: RotorModel, n_time: int, minimum: int = 4,
                         max_rate_step: float = RK4_REAL_STABILITY_LIMIT) -> int:
    """RK4 steps per sample that keep the regularised Coulomb elements stable.

    Near zero rate ``mu tanh(qdot/s)`` is a damper of ``mu/s`` on the hinge coordinate,
    i.e. ``c = (mu/s) sum(shape^2)`` on the mass-normalised modes; explicit RK4 needs
    ``c dt`` below :data:`RK4_REAL_STABILITY_LIMIT` while the element sticks. A larger step
    (``c dt`` up to 4.5, the former default) stays bounded where the rate crosses zero
    quickly (lag and flap hinges) but not on the pitch bearing, where the elastic twist rate
    sticks near zero: at 8 steps per sample instead of 13 its pitch-link harmonics were
    14 % off (of the largest) against 32 steps. 4 steps per sample otherwise.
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

    Parameters
    ----------
    model, op : RotorModel, OperatingPoint
        The rotor and its fixed controls and inflow.
    n_time : int, optional
        Output azimuth samples per revolution (default: the model's grid).
    steps_per_sample : int, optional
        RK4 steps per output sample (default: :func:`rk4_steps_per_sample`, doubled, at
        most twice, if the march diverges).
    y0 : array_like, optional
        Initial guess ``(Nb, 2 nm)`` of the state at psi = 0 (default: rest), e.g.
        :func:`initial_state` of the harmonic-balance orbit.
    tol : float
        Convergence: the Newton step's largest component relative to the state's largest.
    max_iter : int
        Shooting iterations (revolutions marched) at most; the orbit of the last iterate is
        returned either way, ``residual`` tells how far it is from periodic.
    transient_revs : int
        Revolutions marched from ``y0`` before the shooting.

    Returns
    -------
    PeriodicResponse
        The orbit on ``n_time`` azimuths; ``iterations`` is the number of shooting
        iterations, ``residual`` the last relative Newton step.

    Notes
    -----
    The inflow is ``op.inflow`` whatever ``model.options.dynamic_inflow``; the orbit with
    dynamic inflow is :func:`rotor_sim.transient_march.time_march_periodic_dynamic_inflow`.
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
    f = ModalDynamics(model, op)
    y = np.zeros((nb, ns)) if y0 is None else np.array(y0, float).reshape(nb, ns)
    for _ in range(transient_revs):
        y = _march(f, y[:, None, :], n_steps)[0][:, 0]
    floor = state_floor(model)
    J = None                        # (Nb, ns, ns) shooting Jacobian d(Phi(y) - y)/dy
    r_prev = dy = None
    it, err = 0, np.inf
    for it in range(1, max_iter + 1):
        if J is None:
            end, J, rec_y, rec_f = _jacobian_march(f, y, finite_difference_steps(y, floor),
                                                   n_steps, steps_per_sample)
            r = end - y
        else:
            end1, rec_y, rec_f = _march(f, y[:, None, :], n_steps, steps_per_sample)
            r = end1[:, 0] - y
            if not np.all(np.isfinite(r)):
                raise FloatingPointError("time marching diverged (RK4 step too large?)")
            J = broyden_update(J, dy, r - r_prev, floor)
        dy = np.linalg.solve(J, -r[..., None])[..., 0]
        if not np.all(np.isfinite(dy)):
            raise FloatingPointError("time marching diverged (non-finite shooting step)")
        err = float(np.max(np.abs(dy)) / max(np.max(np.abs(y)), 1e-12))
        if err < tol:
            # y is within tol of the fixed point: its march (just recorded) is the orbit
            return _response(f, n, rec_y, rec_f, it, err)
        if r_prev is not None and np.max(np.abs(r)) > REFRESH_CONTRACTION * np.max(np.abs(r_prev)):
            J = None                # poor contraction: differences again at the next iterate
        r_prev = r
        y = y + dy
    _, rec_y, rec_f = _march(f, y[:, None, :], n_steps, steps_per_sample)
    return _response(f, n, rec_y, rec_f, it, err)


def _response(f: ModalDynamics, n: int, rec_y, rec_f, iterations: int, err: float):
    """The recorded march as a :class:`PeriodicResponse` (q, q' and q'' from y and y')."""
    nm = f.nm
    psi = 2 * np.pi * np.arange(n) / n
    return PeriodicResponse(psi, rec_y[..., :nm].copy(), rec_y[..., nm:].copy(),
                            rec_f[..., nm:].copy(), iterations, err, "time_marching")


def broyden_update(J, s, df, floor):
    """Broyden's rank-one update of the per-blade Jacobians ``J`` (Nb, n, n) for the step
    ``s`` and residual change ``df`` (Nb, n), in the state scaled by ``floor`` (the update
    minimises the change of ``J`` in that norm, so the mixed units of q and q' weigh alike)."""
    w = s / floor ** 2
    denom = np.sum(s * w, axis=-1)
    upd = (df - np.einsum("bij,bj->bi", J, s))[:, :, None] * w[:, None, :]
    return J + upd / np.where(denom > 0, denom, np.inf)[:, None, None]
