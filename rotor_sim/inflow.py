"""Rotor inflow: momentum theory with uniform, linear (Drees) and Pitt-Peters distributions.

All models give the induced inflow ratio on the disc as
``lambda_i(r, psi) = lambda_0 + lambda_c (r/R) cos(psi) + lambda_s (r/R) sin(psi)``
(positive down through the disc, normalised by the tip speed); the total inflow adds the
free-stream component ``mu_z`` (positive down through a forward-tilted disc).

Each model is a fixed-point map ``state -> target(state, loads)`` whose fixed point the
trim solves together with the controls:

* ``uniform``: Glauert's momentum theory, ``lambda_0 = C_T / (2 sqrt(mu_x^2 + lambda^2))``;
* ``drees``: the same ``lambda_0`` with Drees' gradients
  ``k_x = 4/3 [(1 - 1.8 mu^2) sqrt(1 + (lambda/mu)^2) - lambda/mu]``, ``k_y = -2 mu``;
* ``pitt_peters``: the steady (static) Pitt-Peters three-state model
  ``[lambda_0, lambda_s, lambda_c] = L [C_T, C_s, C_c]`` with the wake-skew L matrix
  (Peters & HaQuang 1988), where ``C_s`` and ``C_c`` are the first-moment lift loadings
  ``sum(f_z r sin(psi)) / (rho A (Omega R)^2 R)`` (resp. cos); a positive ``C_s`` (more lift
  on the advancing side) raises the inflow there.
"""
from __future__ import annotations

import numpy as np

INFLOW_MODELS = ("uniform", "drees", "pitt_peters")


def mass_flow(mu_x, mu_z, lam0):
    """Total inflow ``lambda``, resultant velocity ``V_T`` and mass-flow parameter ``V_m``."""
    lam = mu_z + lam0
    vt = np.sqrt(mu_x ** 2 + lam ** 2)
    vm = (mu_x ** 2 + lam * (lam + lam0)) / max(vt, 1e-9)
    return lam, vt, vm


def target_inflow(model: str, state, mu_x: float, mu_z: float, ct: float,
                  c_s: float = 0.0, c_c: float = 0.0) -> np.ndarray:
    """The inflow state ``[lambda_0, lambda_c, lambda_s]`` the model asks for."""
    if model not in INFLOW_MODELS:
        raise ValueError(f"unknown inflow model {model!r}; valid: {', '.join(INFLOW_MODELS)}")
    lam0 = float(state[0])
    lam, vt, vm = mass_flow(mu_x, mu_z, lam0)
    vt = max(vt, 1e-6)
    new0 = ct / (2.0 * vt)
    if model == "uniform":
        return np.array([new0, 0.0, 0.0])
    chi = np.arctan2(mu_x, lam)            # wake skew from the shaft axis
    if model == "drees":
        if mu_x < 1e-6:
            kx = 0.0
        else:
            r = lam / mu_x
            kx = 4.0 / 3.0 * ((1 - 1.8 * mu_x ** 2) * np.sqrt(1 + r ** 2) - r)
        ky = -2.0 * mu_x
        return np.array([new0, kx * new0, ky * new0])
    # Pitt-Peters, static: first column with V_T, moment columns with V_m
    x = np.tan(0.5 * chi)
    vm = max(vm, 1e-6)
    l13 = 15.0 * np.pi / 64.0 * x
    lam0_new = new0 + l13 * c_c / vm
    lam_s = 4.0 / (1.0 + np.cos(chi)) * c_s / vm
    lam_c = 4.0 * np.cos(chi) / (1.0 + np.cos(chi)) * c_c / vm + l13 * ct / vt
    return np.array([lam0_new, lam_c, lam_s])


def hover_inflow(ct: float) -> float:
    """Momentum-theory induced inflow in hover, ``sqrt(C_T / 2)``."""
    return float(np.sqrt(ct / 2.0))
