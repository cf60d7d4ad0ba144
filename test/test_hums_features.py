"""The flight-condition-invariant features (rotor_hums.features): zero for identical blades
at any condition, the explicit formula, NaN handling, and the exact chi-square that the
isolation's probabilities rest on."""
import hums_support as hs
import numpy as np
import pytest

from rotor_hums.channels import DEFAULT_LAYOUT as L
from rotor_hums.channels import solution_phasors
from rotor_hums.features import InvariantFeatures, features_of
from rotor_sim.api import solve_rotor
from rotor_sim.flight import FlightCondition

F = features_of(L, 9)


def _explicit(Z):
    bc, hub = F.blade_columns, F.hub_columns
    out = np.zeros_like(Z)
    zb = Z[..., bc, :]
    out[..., bc, :] = zb - zb.mean(axis=-3, keepdims=True)
    out[..., hub, :] = Z[..., hub, :]
    return np.where(F.mask, out, 0)


def test_transform_is_the_deviation_from_the_rotor_mean_and_the_non_4_per_rev_hub():
    rng = np.random.default_rng(1)
    Z = rng.normal(size=(7, L.n_channels, 9)) + 1j * rng.normal(size=(7, L.n_channels, 9))
    np.testing.assert_allclose(F.transform(Z, masked=False), _explicit(Z), atol=1e-15)
    m = F.transform(Z[0])
    assert np.isnan(m[~F.mask]).all() and np.isfinite(m[F.mask]).all()
    # the mask: every blade entry, hub harmonics 1-3 and 5-7 only
    hub = F.mask[F.hub_columns]
    assert hub[:, [1, 2, 3, 5, 6, 7]].all() and not hub[:, [0, 4, 8]].any()
    assert F.mask[F.blade_columns.ravel()].all()
    # a layout in another column order takes the general path and agrees
    G = InvariantFeatures(L, 9)
    G.__dict__["_contiguous"] = False
    np.testing.assert_allclose(G.transform(Z, masked=False), _explicit(Z), atol=1e-15)


def test_a_nan_reaches_only_its_own_channel_and_harmonic():
    Z = np.ones((L.n_channels, 9), complex)
    Z[L.index["blade_2/tip_twist"], 3] = np.nan
    out = F.transform(Z, masked=False)
    bad = np.argwhere(np.isnan(out))
    assert sorted(map(tuple, bad)) == sorted((L.index[f"blade_{k}/tip_twist"], 3)
                                             for k in range(1, 5))


@pytest.mark.slow
@pytest.mark.parametrize("mu, ct", [(0.1, 0.06), (0.3, 0.0726), (0.35, 0.09)])
def test_identical_blades_give_zero_features_at_every_condition(mu, ct):
    z = solution_phasors(solve_rotor(flight=FlightCondition(mu, ct)))
    x = np.abs(np.nan_to_num(F.transform(z))) / L.scale[:, None]
    assert x.max() < 1e-4, (mu, ct, x.max())          # solver tolerance, x Table 2
    # while the common mode (left out) moves with the condition
    z0 = solution_phasors(hs.baseline())
    assert np.max(np.abs(z - z0) / L.scale[:, None]) > 0.01 or (mu, ct) == (0.3, 0.0726)


def test_whitened_deviations_are_an_exact_chi_square():
    # white complex noise of variance s^2 per blade entry: sum |e_k|^2 / s^2 over blades
    # has the expectation Nb - 1 per (quantity, harmonic) -- a projection's rank
    rng = np.random.default_rng(2)
    n, s = 4000, 0.3
    Z = s * (rng.normal(size=(n, L.n_channels, 9))
             + 1j * rng.normal(size=(n, L.n_channels, 9))) / np.sqrt(2)
    e = F.transform(Z, masked=False)[:, F.blade_columns, 1:]          # (n, Nb, Q, 8)
    chi = (np.abs(e) ** 2).sum(axis=1) / s ** 2                        # (n, Q, 8)
    assert chi.mean() == pytest.approx(L.n_blades - 1, rel=0.02)
    assert F.degrees_of_freedom == 6 * 3 * (2 * 8 + 1) + 6 * 2 * 6
