"""Blade structural model: rotating frequencies against analytic, published and
mesh-converged results; mass/stiffness matrix properties and rigid-body energies."""
from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.integrate

from rotor_sim import baseline, trim
from rotor_sim.blade import BladeDefinition, SectionTable
from rotor_sim.structure import NODE_DOF, V1, W1, BladeStructure, V, W

DATA = Path(__file__).resolve().parent / "data"
LB_KG = 0.45359237          # avoirdupois pound, typed here independently of rotor_sim.units


# ----------------------------------------------------------------------------- helpers
def uniform_blade(R=8.0, e_over_R=0.0466, m=10.0, ei_flap=1e8, ei_lag=1e8, gj=1e6,
                  i_polar=0.05, pitch_link=1e6):
    """Uniform, untwisted, hinged blade without lag damper."""
    r = np.array([0.0, R])
    one = np.ones(2)
    sections = SectionTable(radius_m=r, mass_kg_m=m * one, ei_flap_n_m2=ei_flap * one,
                            ei_lag_n_m2=ei_lag * one, gj_n_m2=gj * one,
                            i_polar_kg_m=i_polar * one, i_prop_kg_m=0.0 * one,
                            cg_offset_m=0.0 * one)
    return BladeDefinition(radius_m=R, hinge_offset_m=e_over_R * R, chord_m=0.5,
                           linear_twist_rad=0.0, sections=sections,
                           pitch_link_stiffness_n_m_rad=pitch_link,
                           lag_damper_n_m_s_rad=0.0, reference_pitch_rad=0.0,
                           structural_damping_ratio=0.0)


def lowest_of_kind(struct: BladeStructure, kind: str, n: int = 1):
    freq, vec = struct.eigen()
    kinds, _ = struct.classify(vec)
    sel = [f for f, k in zip(freq, kinds) if k == kind]
    assert len(sel) >= n, f"only {len(sel)} {kind} modes"
    return np.array(sel[:n])


def labelled(mb) -> dict:
    """{'flap 1': Hz, ..., 'lag 1': Hz, ...}: k-th mode of each kind."""
    out, count = {}, {}
    for k, w in zip(mb.kinds, mb.frequencies_rad_s):
        count[k] = count.get(k, 0) + 1
        out[f"{k} {count[k]}"] = w / (2 * np.pi)
    return out


def read_fanplot():
    path = DATA / "fanplot_bowen_davies_hz.csv"
    lines = path.read_text().splitlines()
    header = " ".join(l for l in lines if l.startswith("#"))
    m = re.search(r"Omega_100\s*=\s*([0-9.]+)\s*Hz", header)
    assert m, "fan-plot header must state Omega_100"
    body = "\n".join(l for l in lines if not l.startswith("#"))
    data = np.genfromtxt(io.StringIO(body), delimiter=",", names=True)
    return float(m.group(1)), data


@pytest.fixture(scope="module")
def rotor():
    return baseline.baseline_rotor()


@pytest.fixture(scope="module")
def blade(rotor):
    return rotor.blades[0]


# ------------------------------------------------------------------ rigid articulated limit
@pytest.mark.parametrize("omega", [27.0, 13.5])
def test_rigid_articulated_flap_and_lag_frequencies(omega):
    e = 0.0466
    st = BladeStructure(uniform_blade(e_over_R=e), omega, n_elements=20)
    nu_flap = lowest_of_kind(st, "flap")[0] / omega
    nu_lag = lowest_of_kind(st, "lag")[0] / omega
    # uniform rigid blade hinged at e (fraction of R): nu^2 = 1 + 3e/(2(1-e)), 3e/(2(1-e))
    flap_exact = np.sqrt(1.0 + 1.5 * e / (1.0 - e))
    lag_exact = np.sqrt(1.5 * e / (1.0 - e))
    assert nu_flap == pytest.approx(flap_exact, rel=5e-3)
    assert nu_lag == pytest.approx(lag_exact, rel=5e-3)


def test_rigid_flap_frequency_per_rev_independent_of_rotor_speed():
    b = uniform_blade()
    nu = [lowest_of_kind(BladeStructure(b, om, 20), "flap")[0] / om for om in (27.0, 13.5)]
    assert nu[0] == pytest.approx(nu[1], rel=1e-4)


def test_uniform_hinged_blade_at_rest_has_no_rigid_stiffness():
    """Omega -> 0: the hinged rigid flap and lag modes lose all stiffness (nu -> 0 in Hz)."""
    st = BladeStructure(uniform_blade(), 1e-3, 20)
    assert lowest_of_kind(st, "flap")[0] < 1e-2
    assert lowest_of_kind(st, "lag")[0] < 1e-2


# ----------------------------------------------------------------------------- Wright et al. (1982)
WRIGHT_1982 = {
    0: (3.5160, 22.0345, 61.6972),
    1: (3.6816, 22.1810, 61.8418),
    2: (4.1373, 22.6149, 62.2732),
    3: (4.7973, 23.3203, 62.9850),
    4: (5.5850, 24.2734, 63.9668),
    5: (6.4495, 25.4461, 65.2050),
    6: (7.3604, 26.8091, 66.6840),
    8: (9.2568, 29.9954, 70.2930),
    10: (11.2023, 33.6404, 74.6493),
    12: (13.1702, 37.6031, 79.6145),
}


def cantilever_blade():
    one = np.ones(2)
    sections = SectionTable(radius_m=np.array([0.0, 1.0]), mass_kg_m=one, ei_flap_n_m2=one,
                            ei_lag_n_m2=1e3 * one, gj_n_m2=1e3 * one, i_polar_kg_m=1e-3 * one,
                            i_prop_kg_m=0 * one, cg_offset_m=0 * one)
    return BladeDefinition(radius_m=1.0, hinge_offset_m=0.0, chord_m=0.05,
                           linear_twist_rad=0.0, sections=sections, reference_pitch_rad=0.0,
                           lag_damper_n_m_s_rad=0.0)


@pytest.mark.parametrize("lam", sorted(WRIGHT_1982))
def test_wright_1982_rotating_cantilever_flap_frequencies(lam):
    """Nondimensional omega / sqrt(EI/(m R^4)) with rotation parameter Omega sqrt(m R^4/EI)."""
    st = BladeStructure(cantilever_blade(), float(lam), n_elements=20, root="cantilever")
    got = lowest_of_kind(st, "flap", 3)
    np.testing.assert_allclose(got, WRIGHT_1982[lam], rtol=5e-3)


def test_cantilever_rejects_unknown_root():
    with pytest.raises(ValueError, match="articulated"):
        BladeStructure(cantilever_blade(), 1.0, root="gimbal")


# ----------------------------------------------------------------------------- baseline fan plot
def test_baseline_frequencies_at_100_percent(rotor, blade):
    mb = BladeStructure(blade, rotor.rotor_speed_rad_s, 20).modal_basis()
    f = {k: v * 2 * np.pi / rotor.rotor_speed_rad_s for k, v in labelled(mb).items()}
    assert f["lag 1"] == pytest.approx(0.27, rel=0.05)
    assert f["flap 1"] == pytest.approx(1.04, rel=0.05)
    assert f["flap 2"] == pytest.approx(2.8, rel=0.05)
    assert f["lag 2"] == pytest.approx(4.8, rel=0.05)


@pytest.mark.parametrize("x", [1.0, 0.8])
def test_baseline_against_published_uh60a_fan_plot(blade, x):
    omega_100_hz, data = read_fanplot()
    row = data[np.isclose(data["x"], x)]
    assert row.size == 1
    mb = BladeStructure(blade, x * 2 * np.pi * omega_100_hz, 20).modal_basis()
    got = labelled(mb)
    for col, label in (("f1", "flap 1"), ("f2", "flap 2"), ("f4", "lag 2")):
        assert got[label] == pytest.approx(float(row[col][0]), rel=0.05), (col, label)
    # lag 1 of an articulated blade is set by the hinge offset alone (checked analytically
    # below); the published UH-60A value is 5 % higher because the elastomeric bearing and
    # damper add lag stiffness that this model (a pure hinge) does not have.
    assert got["lag 1"] == pytest.approx(float(row["l1"][0]), rel=0.07)
    assert got["lag 1"] < float(row["l1"][0])


def test_baseline_lag_1_is_the_hinge_offset_value(rotor, blade):
    """Rigid lag about an offset hinge: nu^2 = e S / I (S, I first and second mass moments
    about the hinge); the elastic blade is slightly lower (bending flexibility)."""
    e, R = blade.hinge_offset_m, blade.radius_m
    r = np.linspace(e, R, 20001)
    m = blade.sections.at(r)["mass_kg_m"]
    S = np.trapezoid(m * (r - e), r) + sum(p.mass_kg * (p.radius_m - e) for p in blade.point_masses)
    I = np.trapezoid(m * (r - e) ** 2, r) + sum(p.mass_kg * (p.radius_m - e) ** 2
                                                for p in blade.point_masses)
    nu_rigid = np.sqrt(e * S / I)
    mb = BladeStructure(blade, rotor.rotor_speed_rad_s, 20).modal_basis()
    nu = labelled(mb)["lag 1"] * 2 * np.pi / rotor.rotor_speed_rad_s
    assert nu == pytest.approx(nu_rigid, rel=0.03)
    assert nu < nu_rigid


def test_baseline_mesh_convergence(rotor, blade):
    a = labelled(BladeStructure(blade, rotor.rotor_speed_rad_s, 20).modal_basis())
    b = labelled(BladeStructure(blade, rotor.rotor_speed_rad_s, 40).modal_basis())
    assert len(a) == 7 and a.keys() == b.keys()
    for k in a:
        assert a[k] == pytest.approx(b[k], rel=5e-3), k


def _independent_integral(f, sections, a, b):
    """int_a^b f(r, props(r)) dr with quadrature broken at the table stations."""
    pts = [x for x in sections.radius_m if a < x < b]

    def g(r):
        return f(r, sections.at(np.array([r])))
    return scipy.integrate.quad(g, a, b, points=pts or None, limit=500)[0]


def test_baseline_blade_mass_235_lb(blade):
    m_struct = _independent_integral(lambda r, p: p["mass_kg_m"][0], blade.sections,
                                     blade.hinge_offset_m, blade.radius_m)
    total = m_struct + sum(p.mass_kg for p in blade.point_masses)
    assert total / LB_KG == pytest.approx(235.0, rel=1e-3)
    assert blade.total_mass_kg() / LB_KG == pytest.approx(235.0, rel=1e-3)


def test_baseline_lock_number_with_trim_density(rotor, blade):
    rho = trim.density_for(trim.FlightCondition(), baseline.baseline_aircraft(), rotor.solidity,
                           rotor.tip_speed_m_s, rotor.radius_m)
    # the density must make the weight equal C_T/sigma = 0.0726 of the paper
    W = 16500.0 * 4.4482216152605
    A = np.pi * rotor.radius_m ** 2
    ct_over_sigma = W / (rho * A * rotor.tip_speed_m_s ** 2 * rotor.solidity)
    assert ct_over_sigma == pytest.approx(0.0726, rel=1e-6)
    assert baseline.lock_number(blade, rho) == pytest.approx(8.0, rel=0.02)
    # Lock number again, with an independently integrated flap inertia
    e = blade.hinge_offset_m
    i_beta = (_independent_integral(lambda r, p: p["mass_kg_m"][0] * (r - e) ** 2,
                                    blade.sections, e, blade.radius_m)
              + sum(p.mass_kg * (p.radius_m - e) ** 2 for p in blade.point_masses))
    gamma = rho * 6.0 * blade.chord_m * blade.radius_m ** 4 / i_beta
    assert gamma == pytest.approx(8.0, rel=0.02)
    assert baseline.lock_number(blade, rho) == pytest.approx(gamma, rel=1e-3)


# ----------------------------------------------------------------------------- matrices
@pytest.mark.parametrize("which", ["baseline", "uniform"])
def test_mass_stiffness_symmetric_and_mass_positive_definite(rotor, blade, which):
    b = blade if which == "baseline" else uniform_blade()
    st = BladeStructure(b, rotor.rotor_speed_rad_s, 20)
    M, K = st.M, st.K
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-12 * np.abs(M).max())
    np.testing.assert_allclose(K, K.T, rtol=0, atol=1e-12 * np.abs(K).max())
    np.linalg.cholesky(M)                       # raises if M is not positive definite
    assert np.linalg.eigvalsh(M).min() > 0


def _rigid_vector(st: BladeStructure, dof_value, dof_slope):
    """FE vector of a rigid rotation about the hinge in one bending plane."""
    e = st.blade.hinge_offset_m
    q = np.zeros(NODE_DOF * st.nodes.size)
    q[dof_value::NODE_DOF] = st.nodes - e
    q[dof_slope::NODE_DOF] = 1.0
    return q[st.free]


def test_rigid_body_energies_of_baseline_blade(rotor, blade):
    """Rigid flap/lag rotations about the hinge: kinetic and centrifugal energies equal
    the independently integrated I_beta, Omega^2 int m r (r - e) and Omega^2 e S_beta."""
    om = rotor.rotor_speed_rad_s
    st = BladeStructure(blade, om, 20)
    e, R = blade.hinge_offset_m, blade.radius_m
    sec, pm = blade.sections, blade.point_masses
    i_beta = (_independent_integral(lambda r, p: p["mass_kg_m"][0] * (r - e) ** 2, sec, e, R)
              + sum(p.mass_kg * (p.radius_m - e) ** 2 for p in pm))
    s_beta = (_independent_integral(lambda r, p: p["mass_kg_m"][0] * (r - e), sec, e, R)
              + sum(p.mass_kg * (p.radius_m - e) for p in pm))
    cf = (_independent_integral(lambda r, p: p["mass_kg_m"][0] * r * (r - e), sec, e, R)
          + sum(p.mass_kg * p.radius_m * (p.radius_m - e) for p in pm))

    qf = _rigid_vector(st, W, W1)
    ql = _rigid_vector(st, V, V1)
    assert qf @ st.M @ qf == pytest.approx(i_beta, rel=2e-3)
    assert ql @ st.M @ ql == pytest.approx(i_beta, rel=2e-3)
    assert qf @ st.K @ qf == pytest.approx(om ** 2 * cf, rel=2e-3)
    # rigid lag stiffness = centrifugal term minus lag softening, Omega^2 (cf - I_beta):
    # a small difference of two large terms, so compare on the scale of those terms
    assert ql @ st.K @ ql == pytest.approx(om ** 2 * e * s_beta, abs=2e-3 * om ** 2 * cf)
    assert ql @ st.K @ ql == pytest.approx(om ** 2 * (cf - i_beta), abs=2e-3 * om ** 2 * cf)
    assert qf @ st.M @ ql == pytest.approx(0.0, abs=1e-9 * i_beta)


def test_blades_of_one_structure_share_their_fe_model_and_modes():
    """A rotor of identical blades builds one FE model; a faulted rotor built with the
    baseline's model takes over every blade whose structure is unchanged (a pitch offset
    or a root nonlinearity does not change it, a crack does) and equals a model built from
    scratch."""
    from rotor_sim.faults import FaultSpec, apply_faults
    from rotor_sim.rotor_model import ModelOptions, RotorModel
    from rotor_sim.structure import same_structure
    rotor = baseline.baseline_rotor()
    base = RotorModel(rotor, ModelOptions())
    assert all(s is base.structures[0] for s in base.structures)
    for kind, shared in (("torsion_crack", False), ("track_split", True),
                         ("friction_pitch_control", True)):
        faulted = apply_faults(rotor, [FaultSpec(kind)], 1.0)
        assert same_structure(faulted.blades[0], rotor.blades[0]) == shared, kind
        reused = RotorModel(faulted, ModelOptions(), reuse=base)
        scratch = RotorModel(faulted, ModelOptions())
        assert (reused.structures[0] is base.structures[0]) == shared, kind
        if shared:
            assert all(s is base.structures[0] for s in reused.structures[1:])
        else:
            # a crack's segment meshes every blade alike (apply_faults): the undamaged
            # blades share one new model among themselves
            assert all(s is reused.structures[1] for s in reused.structures[2:])
            assert reused.structures[1] is not base.structures[0]
        for name in ("M", "K", "C", "freq", "phi_w", "phi_v", "phi_p", "phi_w1", "phi_v1",
                     "coriolis", "pitch_offset", "r"):
            np.testing.assert_array_equal(getattr(reused, name), getattr(scratch, name),
                                          err_msg=f"{kind}: {name}")
