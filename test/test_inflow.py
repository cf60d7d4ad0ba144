"""Inflow models: momentum-theory fixed points, Drees and Pitt-Peters distributions
against the formulas typed here from the literature."""
from __future__ import annotations

import numpy as np
import pytest

from rotor_sim import inflow
from rotor_sim.inflow import target_inflow

CT = 0.0726 * 0.0826     # paper's C_T/sigma times solidity


def fixed_point(model, mu_x, mu_z, ct, c_s=0.0, c_c=0.0, relax=0.5, n=200):
    """Iterate the relaxed map state <- (1 - relax) state + relax target(state)."""
    state = np.array([0.05, 0.0, 0.0])
    for _ in range(n):
        state = (1 - relax) * state + relax * target_inflow(model, state, mu_x, mu_z, ct, c_s, c_c)
    assert np.allclose(target_inflow(model, state, mu_x, mu_z, ct, c_s, c_c), state,
                       rtol=1e-12, atol=1e-14), "map did not reach a fixed point"
    return state


@pytest.mark.parametrize("ct", [0.002, CT, 0.012])
def test_uniform_hover_fixed_point_is_sqrt_ct_over_2(ct):
    lam = fixed_point("uniform", 0.0, 0.0, ct)
    assert lam[0] == pytest.approx(np.sqrt(ct / 2), rel=1e-10)
    assert lam[1] == 0.0 and lam[2] == 0.0
    assert inflow.hover_inflow(ct) == pytest.approx(np.sqrt(ct / 2), rel=1e-14)


@pytest.mark.parametrize("mu", [0.1, 0.3])
def test_uniform_forward_flight_satisfies_glauert(mu):
    """lambda_i = C_T / (2 sqrt(mu^2 + lambda^2)), lambda = mu_z + lambda_i."""
    mu_z = 0.02
    lam = fixed_point("uniform", mu, mu_z, CT)[0]
    assert lam == pytest.approx(CT / (2 * np.sqrt(mu ** 2 + (mu_z + lam) ** 2)), rel=1e-10)
    if mu >= 0.3:      # high-speed limit: lambda_i -> C_T / (2 mu)
        assert lam == pytest.approx(CT / (2 * mu), rel=0.01)


@pytest.mark.parametrize("state0", [0.01, 0.035, 0.08])
def test_pitt_peters_reduces_to_uniform_in_hover(state0):
    s = np.array([state0, 0.0, 0.0])
    pp = target_inflow("pitt_peters", s, 0.0, 0.0, CT, 0.0, 0.0)
    un = target_inflow("uniform", s, 0.0, 0.0, CT)
    np.testing.assert_allclose(pp, un, rtol=1e-14, atol=1e-16)
    lam_pp = fixed_point("pitt_peters", 0.0, 0.0, CT)
    assert lam_pp[0] == pytest.approx(np.sqrt(CT / 2), rel=1e-10)
    np.testing.assert_allclose(lam_pp[1:], 0.0, atol=1e-15)


def drees_gradients(mu, lam):
    """Drees (1949): k_x = 4/3 (1 - cos chi - 1.8 mu^2) / sin chi, k_y = -2 mu, tan chi = mu/lam."""
    chi = np.arctan(mu / lam)
    kx = 4.0 / 3.0 * (1.0 - np.cos(chi) - 1.8 * mu ** 2) / np.sin(chi)
    return kx, -2.0 * mu


@pytest.mark.parametrize("lam0, mu_z", [(0.01, 0.03), (0.008, 0.0), (0.012, -0.01)])
def test_drees_gradients_at_mu_03(lam0, mu_z):
    mu = 0.3
    out = target_inflow("drees", np.array([lam0, 0.0, 0.0]), mu, mu_z, CT)
    lam = mu_z + lam0
    new0 = CT / (2 * np.sqrt(mu ** 2 + lam ** 2))
    kx, ky = drees_gradients(mu, lam)
    assert out[0] == pytest.approx(new0, rel=1e-12)
    assert out[1] == pytest.approx(kx * new0, rel=1e-10)
    assert out[2] == pytest.approx(ky * new0, rel=1e-12)
    # sanity: at mu = 0.3 the fore-aft gradient is positive (more inflow aft)
    assert out[1] > 0


def test_drees_in_hover_is_uniform():
    s = np.array([0.03, 0.0, 0.0])
    np.testing.assert_allclose(target_inflow("drees", s, 0.0, 0.0, CT),
                               target_inflow("uniform", s, 0.0, 0.0, CT), atol=1e-16)


@pytest.mark.parametrize("mu, mu_z", [(0.05, 0.0), (0.1, 0.01), (0.3, 0.03), (0.4, 0.05)])
def test_pitt_peters_skew_ratio_without_moments(mu, mu_z):
    lam0 = fixed_point("pitt_peters", mu, mu_z, CT)
    lam = mu_z + lam0[0]
    chi = np.arctan2(mu, lam)              # wake skew angle from the shaft axis
    assert lam0[1] / lam0[0] == pytest.approx(15 * np.pi / 32 * np.tan(chi / 2), rel=1e-10)
    assert lam0[2] == pytest.approx(0.0, abs=1e-16)
    # with zero moments the mean inflow is Glauert's
    assert lam0[0] == pytest.approx(CT / (2 * np.sqrt(mu ** 2 + lam ** 2)), rel=1e-10)


def test_pitt_peters_advancing_side_lift_raises_inflow_there():
    s = np.array([0.01, 0.0, 0.0])
    base = target_inflow("pitt_peters", s, 0.3, 0.03, CT, 0.0, 0.0)
    more = target_inflow("pitt_peters", s, 0.3, 0.03, CT, 1e-4, 0.0)
    assert more[2] > base[2]


def test_unknown_model_raises_naming_valid_models():
    with pytest.raises(ValueError) as err:
        target_inflow("vortex_ring", np.zeros(3), 0.1, 0.0, CT)
    msg = str(err.value)
    assert "vortex_ring" in msg
    for name in ("uniform", "drees", "pitt_peters"):
        assert name in msg
