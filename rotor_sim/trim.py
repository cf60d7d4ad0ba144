"""Coupled propulsive trim in steady level forward flight.

Unknowns: collective ``theta0``, lateral and longitudinal cyclic ``theta1c``/``theta1s``
(blade pitch ``theta0 + theta1c cos(psi) + theta1s sin(psi)``), fuselage (= shaft) pitch
``pitch`` (rad, positive nose down, i.e. forward shaft tilt, REP-103 sense about +y left)
and roll ``roll`` (rad, positive right side down), and the inflow state
``[lambda_0, lambda_c, lambda_s]``. Equations: the three force and the roll/pitch moment
balances about the centre of gravity (rotor hub loads from the blade response, weight,
fuselage drag through the c.g., tail-rotor side force), and the inflow model's fixed point.
The tail-rotor force follows from the yaw balance. The blade response is solved for every
trial set of unknowns (warm-started harmonic balance with a reused factorisation); the
Newton iteration on the trim unknowns starts from a finite-difference Jacobian and
updates it by Broyden's method.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .baseline import Aircraft
from .flight import (  # noqa: F401 - re-exported: FlightCondition owns its bounds
    ADVANCE_RATIO_RANGE,
    CT_SIGMA_RANGE,
    DEFAULT_ADVANCE_RATIO,
    DEFAULT_CT_SIGMA,
    FlightCondition,
)
from .inflow import target_inflow
from .loads import ForceSummation, RotorLoads
from .response import HarmonicBalance, PeriodicResponse
from .rotor_model import OperatingPoint, RotorModel

TRIM_NAMES = ("theta0", "theta1c", "theta1s", "pitch", "roll", "lambda0", "lambda_c", "lambda_s")


@dataclass
class TrimResult:
    x: np.ndarray                     # trim unknowns, TRIM_NAMES order
    residual: np.ndarray              # normalised balance residuals (5 balances + 3 inflow)
    balance_n: np.ndarray             # force (N) and moment (N m) residuals, (5,)
    response: PeriodicResponse
    loads: RotorLoads
    op: OperatingPoint
    iterations: int
    rotor_solves: int
    tail_rotor_force_n: float
    fuselage_drag_n: float
    converged: bool
    history: list = field(default_factory=list)
    jacobian: np.ndarray | None = None   # final Broyden estimate d residual / d x (warm starts)

    def value(self, name):
        return float(self.x[TRIM_NAMES.index(name)])


def density_for(flight: FlightCondition, aircraft: Aircraft, solidity: float,
                tip_speed_m_s: float, radius_m: float) -> float:
    """Air density at which the weight gives the requested C_T/sigma."""
    area = np.pi * radius_m ** 2
    return aircraft.weight_n / (flight.thrust_coefficient_over_solidity * solidity
                                * area * tip_speed_m_s ** 2)


class Trim:
    """Propulsive trim of a :class:`RotorModel` with an :class:`Aircraft`."""

    def __init__(self, model: RotorModel, aircraft: Aircraft, flight: FlightCondition):
        flight.validate()
        self.model, self.aircraft, self.flight = model, aircraft, flight
        self.hb = HarmonicBalance(model)
        self.fs = ForceSummation(model)
        self.rotor_solves = 0
        self._q: np.ndarray | None = None
        self.mu = flight.advance_ratio

    # ---------------------------------------------------------------------------------
    def operating_point(self, x) -> OperatingPoint:
        pitch = x[3]
        return OperatingPoint(mu_x=self.mu * np.cos(pitch), mu_z=self.mu * np.sin(pitch),
                              inflow=np.array(x[5:8]), theta0=x[0], theta1c=x[1],
                              theta1s=x[2], density_kg_m3=self.model.density)

    def rotor(self, x, reuse=True):
        op = self.operating_point(x)
        resp = self.hb.solve(op, q0=self._q, reuse_jacobian=reuse and self._q is not None)
        self._q = resp.q
        self.rotor_solves += 1
        return op, resp, self.fs(resp, op)

    def balance(self, x, loads: RotorLoads):
        """Force/moment residuals about the c.g. (body = hub frame) and tail-rotor force."""
        ac, m = self.aircraft, self.model
        pitch, roll = x[3], x[4]
        W = ac.weight_n
        V = self.mu * m.omega * m.radius
        drag = 0.5 * m.density * V * V * ac.fuselage_drag_area_m2
        F = loads.hub_force_n.mean(axis=0)
        M = loads.hub_moment_n_m.mean(axis=0)
        grav = W * np.array([np.sin(pitch) * np.cos(roll), -np.sin(roll),
                             -np.cos(pitch) * np.cos(roll)])
        dragv = drag * np.array([-np.cos(pitch), 0.0, -np.sin(pitch)])
        r_hub = np.array([ac.cg_forward_of_hub_m, 0.0, ac.hub_height_above_cg_m])
        r_tr = np.array([-ac.tail_rotor_arm_m, 0.0, ac.tail_rotor_height_m])
        m_rot = M + np.cross(r_hub, F)
        t_y = m_rot[2] / ac.tail_rotor_arm_m        # yaw balance: -l_tr * T_y + M_z = 0
        f_tr = np.array([0.0, t_y, 0.0])
        force = F + grav + dragv + f_tr
        moment = m_rot + np.cross(r_tr, f_tr)
        bal = np.array([force[0], force[1], force[2], moment[0], moment[1]])
        return bal, t_y, drag

    def residual(self, x, loads: RotorLoads):
        m = self.model
        bal, t_y, drag = self.balance(x, loads)
        W, R = self.aircraft.weight_n, m.radius
        norm = np.array([W, W, W, W * R, W * R])
        op = self.operating_point(x)
        c_s, c_c = loads.lift_moment_coefficients
        lam_t = target_inflow(m.options.inflow, x[5:8], op.mu_x, op.mu_z,
                              loads.thrust_coefficient, c_s, c_c)
        return np.concatenate([bal / norm, (x[5:8] - lam_t) / 0.01]), bal, t_y, drag

    def initial_guess(self):
        m, ac = self.model, self.aircraft
        ct = ac.weight_n / (m.density * np.pi * m.radius ** 2 * (m.omega * m.radius) ** 2)
        mu = max(self.mu, 1e-3)
        lam = np.sqrt(ct / 2)
        for _ in range(50):
            lam = ct / (2 * np.sqrt(mu ** 2 + lam ** 2))
        sigma_a = m.rotor.solidity * m.airfoil.lift_slope_per_rad
        # rigid-blade momentum estimates: theta_75 = 6 C_T/(sigma a) + 3/2 lambda (+ margin for
        # the profile drag and the elastic twist), cyclic and shaft tilt growing with speed
        th75 = 6 * ct / sigma_a + 1.5 * (lam + 0.02)
        return np.array([th75, 0.02 * self.mu / 0.3, -0.2 * self.mu, 0.05 * self.mu / 0.3, 0.0,
                         lam, 0.0, 0.0])

    def solve(self, x0=None, tol=1e-6, max_iter=30, fd_step=1e-4, jacobian=None,
              q0=None) -> TrimResult:
        """Newton-Broyden iteration on the trim unknowns. ``tol`` on the normalised residual.

        ``jacobian``: a starting estimate of d residual / d x (e.g. the baseline's final
        one, :attr:`TrimResult.jacobian`) that skips the finite-difference Jacobian; a fault
        re-trim from the baseline state then costs a few rotor solves instead of ~13.
        ``q0``: modal response ``(Nb, N, nm)`` to start the first periodic solve from.
        """
        if q0 is not None:
            self._q = np.array(q0, dtype=float)
        x = self.initial_guess() if x0 is None else np.array(x0, dtype=float)
        op, resp, loads = self.rotor(x, reuse=False)
        r, bal, t_y, drag = self.residual(x, loads)
        n = x.size
        if jacobian is not None:
            J = np.array(jacobian, dtype=float)
        else:
            J = np.zeros((n, n))
            for j in range(n):
                xp = x.copy()
                xp[j] += fd_step
                _, _, lp = self.rotor(xp)
                J[:, j] = (self.residual(xp, lp)[0] - r) / fd_step
        self._q = resp.q
        history = [float(np.max(np.abs(r)))]
        it = 0
        for it in range(1, max_iter + 1):   # noqa: B007 - the count is reported after
            if np.max(np.abs(r)) < tol:
                break
            dx = np.linalg.solve(J, -r)
            lim = 0.1                              # rad / inflow: cap wild first steps
            if np.max(np.abs(dx)) > lim:
                dx *= lim / np.max(np.abs(dx))
            x_new = x + dx
            op, resp, loads = self.rotor(x_new)
            r_new, bal, t_y, drag = self.residual(x_new, loads)
            dr = r_new - r
            J += np.outer(dr - J @ dx, dx) / (dx @ dx)        # Broyden rank-one update
            x, r = x_new, r_new
            history.append(float(np.max(np.abs(r))))
        converged = bool(np.max(np.abs(r)) < tol)
        if not converged:
            # tighten: a fresh periodic solve (no reused factorisation) at the final point
            op, resp, loads = self.rotor(x, reuse=False)
            r, bal, t_y, drag = self.residual(x, loads)
            converged = bool(np.max(np.abs(r)) < 10 * tol)
        return TrimResult(x=x, residual=r, balance_n=bal, response=resp, loads=loads, op=op,
                          iterations=it, rotor_solves=self.rotor_solves, tail_rotor_force_n=t_y,
                          fuselage_drag_n=drag, converged=converged, history=history,
                          jacobian=J)
