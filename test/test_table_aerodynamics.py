"""Section loads from airfoil tables (``ModelOptions(airfoil="c81")``).

Independent checks: tables holding the linear law reproduce the linear section loads
(the separate implementation in ``aerodynamics.py``), with and without an aerodynamic
centre off the elastic axis; the analytic Jacobian against central differences; a
constant Cm0 on a rigid blade in hover gives the analytic steady torsion moment; the
harmonic balance and RK4 time marching agree with the tables; the linear law stays
bit-identical to the base values; the section map's bad input is refused naming it.
"""
from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import graph_support
import numpy as np
import pytest

from rotor_sim import api, baseline
from rotor_sim.aerodynamics import MACH_CAP, section_load_parts
from rotor_sim.airfoil_tables import AirfoilTable, CoefficientTable
from rotor_sim.blade import Airfoil
from rotor_sim.flight import FlightCondition
from rotor_sim.rotor_model import ModelOptions, OperatingPoint, RotorModel
from rotor_sim.table_aerodynamics import (
    SectionMap,
    SectionPolars,
    load_section_map,
    table_load_parts,
)
from rotor_sim.time_march import initial_state, time_march_periodic

A_SOUND = 340.3
RHO = 1.2
CHORD = 0.53
LINEAR = Airfoil(lift_slope_per_rad=6.0, cd0=0.008, cd2_per_rad2=0.3, cm0=-0.02)
DATA = Path(__file__).resolve().parent / "data"


def _linear_law_table(af: Airfoil) -> AirfoilTable:
    """The linear law sampled finely enough that bilinear interpolation is exact to
    ~1e-4 relative (0.1 deg, Mach 0.005); the Prandtl-Glauert factor held above MACH_CAP."""
    alpha = np.concatenate([[-180.0], np.arange(-30.0, 30.001, 0.1), [180.0]])
    mach = np.arange(0.0, 0.9501, 0.005)
    a = np.deg2rad(alpha)[:, None]
    beta = np.sqrt(1.0 - np.minimum(mach, MACH_CAP) ** 2)[None, :]
    cl = af.lift_slope_per_rad * a / beta
    cd = np.broadcast_to(af.cd0 + af.cd2_per_rad2 * a * a, cl.shape)
    cm = np.full(cl.shape, af.cm0)
    return AirfoilTable("LINEAR", *(CoefficientTable(alpha, mach, v) for v in (cl, cd, cm)))


def _polars(table, aft_m=0.0, n_stations=4):
    """Polars of one blade with ``n_stations`` stations, the quarter chord ``aft_m`` aft
    of the elastic axis everywhere (no sweep: the offset is constant)."""
    smap = SectionMap(((0.0, "t"), (1.0, "t")), {"t": table}, np.array([0.0, 1.0]),
                      np.array([aft_m, aft_m]) / 8.0, 0.0)
    r = np.linspace(0.3, 0.95, n_stations)[None, :]
    return SectionPolars(smap, r, 8.0, np.array([CHORD]))


def _states(n=4, seed=0):
    """(u_t, u_p, theta, theta_dot) of shape (1, n, 4): attached flow, Mach 0.2-0.8."""
    rng = np.random.default_rng(seed)
    u_t = rng.uniform(70.0, 270.0, (1, n, 4))
    u_p = rng.uniform(-15.0, 15.0, (1, n, 4))
    theta = rng.uniform(-0.05, 0.2, (1, n, 4))
    theta_dot = rng.uniform(-0.5, 0.5, (1, n, 4))
    return u_t, u_p, theta, theta_dot


@pytest.mark.parametrize("aft_m", [0.0, 0.1])
def test_tables_of_the_linear_law_give_the_linear_section_loads(aft_m):
    """Forces and moment (moment transfer to the axis, the 3/4-chord lever) to 1e-3 of
    their largest; the Jacobian to 1e-2 (a bilinear table's slopes are the secants of its
    cells, first order in the cell: 2 % off in the Mach slope of 1/beta at M 0.8)."""
    af = Airfoil(LINEAR.lift_slope_per_rad, LINEAR.cd0, LINEAR.cd2_per_rad2, LINEAR.cm0,
                 ac_offset_chords=-aft_m / CHORD)
    pol = _polars(_linear_law_table(LINEAR), aft_m)
    x = _states()
    F_t, dF_t = table_load_parts(*x, pol, CHORD, RHO, A_SOUND, jacobian=True)
    F_l, dF_l = section_load_parts(*x, af, CHORD, RHO, A_SOUND, jacobian=True)
    for k in range(3):
        scale = np.abs(F_l[k]).max()
        assert np.abs(F_t[k] - F_l[k]).max() < 1e-3 * scale, k
        for j in range(4):
            a, b = np.broadcast_to(dF_t[k][j], x[0].shape), np.broadcast_to(dF_l[k][j], x[0].shape)
            s = max(np.abs(b).max(), 1e-9)
            assert np.abs(a - b).max() < 1e-2 * s, (k, j)


@pytest.fixture(scope="module")
def blade_polars():
    """The committed tables on a blade's stations (swept tip included)."""
    return SectionPolars(load_section_map(), np.linspace(0.2, 0.995, 12)[None, :], 8.169,
                         np.array([0.527]))


def test_jacobian_matches_central_differences(blade_polars):
    x = [np.broadcast_to(v, (1, 4, 12)).copy() for v in
         (np.array([90.0, 150.0, 210.0, 275.0])[None, :, None], 4.0, 0.07, 0.3)]
    x[2] = x[2] + np.linspace(-0.03, 0.05, 12)
    F, dF = table_load_parts(*x, blade_polars, 0.527, RHO, A_SOUND, jacobian=True)
    for j in range(4):
        h = 1e-6 * max(1.0, float(np.abs(x[j]).max()))
        xp = [v.copy() for v in x]
        xm = [v.copy() for v in x]
        xp[j] += h
        xm[j] -= h
        Fp, _ = table_load_parts(*xp, blade_polars, 0.527, RHO, A_SOUND)
        Fm, _ = table_load_parts(*xm, blade_polars, 0.527, RHO, A_SOUND)
        for k in range(3):
            fd = (Fp[k] - Fm[k]) / (2 * h)
            an = np.broadcast_to(dF[k][j], fd.shape)
            assert np.abs(an - fd).max() < 1e-5 * max(np.abs(fd).max(), 1e-6), (k, j)


def test_leishman_beddoes_lag_applies_to_the_moment_too():
    """With the a.c. on the axis and no pitch rate, a lag ``d`` is the section at the
    angle ``theta - d`` for all three coefficients (the moment follows the lagged angle)."""
    pol = _polars(load_section_map().tables["sc1095"], 0.0)
    u_t, u_p, theta, _ = _states(seed=4)
    rate = np.zeros_like(theta)
    lag = np.full(theta.shape, np.deg2rad(1.5))
    F_lag, _ = table_load_parts(u_t, u_p, theta, rate, pol, CHORD, RHO, A_SOUND, alpha_lag=lag)
    F_ref, _ = table_load_parts(u_t, u_p, theta - lag, rate, pol, CHORD, RHO, A_SOUND)
    F_qs, _ = table_load_parts(u_t, u_p, theta, rate, pol, CHORD, RHO, A_SOUND)
    for k in range(3):
        np.testing.assert_allclose(F_lag[k], F_ref[k], rtol=1e-12, atol=1e-9)
    assert np.abs(F_lag[2] - F_qs[2]).max() > 1e-3 * np.abs(F_qs[2]).max()


def test_swept_tip_puts_the_quarter_chord_aft_and_lowers_the_table_mach(blade_polars):
    """SONATA's quarter-chord line: on the axis to 0.93 R, 195.79 mm aft at the tip
    (18.9 deg of sweep)."""
    r = np.linspace(0.2, 0.995, 12)
    aft = -blade_polars.ac_offset_chords[0] * 0.527
    np.testing.assert_allclose(aft[r < 0.93], 0.0, atol=1e-15)
    expect = 0.19579 * (r[r > 0.93] - 0.93) / 0.07 * 8.169 / 8.178
    np.testing.assert_allclose(aft[r > 0.93], expect, rtol=1e-9)
    cos_sweep = np.cos(np.arctan(0.19579 / (0.07 * 8.178)))
    np.testing.assert_allclose(blade_polars.mach_factor[0, 0, r > 0.93], cos_sweep, rtol=1e-9)
    assert np.rad2deg(np.arccos(cos_sweep)) == pytest.approx(18.9, abs=0.05)


def test_constant_cm0_gives_the_analytic_torsion_moment_of_a_rigid_blade_in_hover():
    """A rigid (undeformed, ``q = 0``) blade in hover without inflow: the section sees
    ``u_t = Omega r``, ``u_p = 0``; with Cl = Cd = 0 and Cm = Cm0 the spanwise moment is
    ``int 1/2 rho (Omega r)^2 c^2 Cm0 dr`` over the aerodynamic span, exactly."""
    cm0 = -0.03
    alpha = np.array([-180.0, 0.0, 180.0])
    mach = np.array([0.0, 1.0])
    zero = np.zeros((3, 2))
    table = AirfoilTable("CM0", CoefficientTable(alpha, mach, zero),
                         CoefficientTable(alpha, mach, zero),
                         CoefficientTable(alpha, mach, np.full((3, 2), cm0)))
    model = RotorModel(baseline.baseline_rotor(), ModelOptions(airfoil="c81"),
                       density_kg_m3=RHO)
    smap = SectionMap(((0.0, "t"), (1.0, "t")), {"t": table}, np.array([0.93, 1.0]),
                      np.array([0.0, 0.0]), 0.0)
    model.polars = SectionPolars(smap, model.r / model.radius, model.radius, model.chord)
    op = OperatingPoint(0.0, 0.0, np.zeros(3), np.deg2rad(8.0), 0.0, 0.0, RHO)
    psi = 2 * np.pi * np.arange(8) / 8
    q = np.zeros((model.nb, psi.size, model.n_modes))
    sec = model.kinematics_and_loads(q, q, op, psi, forces=False)
    total = sec["airload"][..., 2].sum(axis=-1)              # (Nb, N), N m
    b = model.rotor.blades[0]
    r_c, R, c = b.root_cutout_m, model.radius, b.chord_m
    expect = 0.5 * RHO * model.omega ** 2 * c * c * cm0 * (R ** 3 - r_c ** 3) / 3.0
    np.testing.assert_allclose(total, expect, rtol=1e-9)


def test_section_map_errors_name_the_file_and_the_choices(tmp_path):
    src = load_section_map()
    assert set(src.tables) == {"sc1095", "sc1094r8"}
    text = (Path(baseline.config_dir()) / "airfoils" / "sections.yaml").read_text()
    (tmp_path / "sections.yaml").write_text(text.replace("[4089.0, sc1094r8]",
                                                         "[4089.0, sc1096]"))
    with pytest.raises(ValueError, match=r"sc1096.*the tables are \['sc1094r8', 'sc1095'\]"):
        load_section_map(tmp_path)
    (tmp_path / "sections.yaml").write_text("sections: 3\n")
    with pytest.raises(ValueError, match="sections.yaml: cannot read the section map"):
        load_section_map(tmp_path)


def test_unknown_airfoil_model_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match=r"airfoil must be one of \('linear', 'c81'\)"):
        ModelOptions(airfoil="xfoil").validate()


# ------------------------------------------------------------------------ whole-rotor checks
@pytest.fixture(scope="module")
def c81_solution():
    return api.solve_rotor(flight=FlightCondition(0.3), options=ModelOptions(airfoil="c81"))


def test_linear_law_is_the_default_and_bit_identical_to_the_base_values(baseline_solution):
    """The default trim against the values the base revision printed (same code path for
    the linear law: equal to the last digit on this machine's BLAS; 1e-12 allows another
    BLAS kernel's summation order)."""
    ref = json.loads((DATA / "linear_trim_base.json").read_text())
    sol = baseline_solution
    assert sol.options.airfoil == "linear"
    for k, v in ref["trim_deg"].items():
        assert sol.trim_deg[k] == pytest.approx(v, rel=1e-12, abs=1e-15), k
    pl = sol.channel("pitch_link")[0]
    np.testing.assert_allclose(pl, ref["pitch_link_n"], rtol=1e-12, atol=1e-9)


def test_c81_trim_converges_with_the_pitching_moment_in_the_torsion(c81_solution):
    sol = c81_solution
    assert sol.converged
    # the sections' nose-down moment (Cm < 0, Mach tuck) twists the tip nose down
    assert np.mean(sol.channel("tip_twist")[0]) < np.deg2rad(-1.0)


@pytest.mark.slow
def test_time_marching_agrees_with_harmonic_balance_with_tables(c81_solution):
    """Tip flap, lag and twist harmonics 0-4 within 1 % of their largest (the tolerance of
    the linear-law comparison, test_response.py)."""
    from test_response import _assert_methods_agree
    sol = c81_solution
    tm = time_march_periodic(sol.model, sol.trim.op, y0=initial_state(sol.trim.response))
    _assert_methods_agree(sol.trim.response, tm, sol.model, blades=[0])


def _trim_cli(*args):
    return subprocess.run([graph_support.executable("rotor_trim"), *args], capture_output=True,
                          text=True, timeout=600)


def test_rotor_trim_prints_the_pitch_link_with_the_tables(c81_solution):
    """The installed console script, as a user runs it: the pitch-link line equals the
    library's trim (to the printed digits)."""
    out = _trim_cli("--airfoil", "c81")
    assert out.returncode == 0, out.stderr
    m = re.search(r"pitch-link peak to peak (\d+) lb, 1-5/rev ([\d / ]+) lb "
                  r"\(section coefficients: c81\)", out.stdout)
    assert m, out.stdout
    sol = c81_solution
    pl = sol.channel("pitch_link")[0] / 4.4482216152605          # N -> lb
    assert int(m.group(1)) == pytest.approx(pl.max() - pl.min(), abs=1.0)
    mag, _ = sol.harmonics("pitch_link", 5)
    printed = [int(x) for x in m.group(2).split(" / ")]
    np.testing.assert_allclose(printed, mag[0, 1:] / 4.4482216152605, atol=1.0)


def test_rotor_trim_refuses_an_unknown_section_law_naming_the_choices():
    out = _trim_cli("--airfoil", "xfoil")
    assert out.returncode == 2
    assert "invalid choice: 'xfoil'" in out.stderr and "'linear', 'c81'" in out.stderr
