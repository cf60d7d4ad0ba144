"""Periodic blade response by time marching: RK4 with Newton shooting on the initial state.

The second, independent method next to :class:`~rotor_sim.response.HarmonicBalance`: it
shares only the equations of motion (:meth:`RotorModel.kinematics_and_loads`) with it, so
the two cross-check each other; it is the method for non-smooth root elements (freeplay,
friction).
"""
from __future__ import annotations

import numpy as np

from .response import PeriodicResponse
from .rotor_model import OperatingPoint, RotorModel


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
