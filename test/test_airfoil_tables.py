"""C81 airfoil tables: the reader against tables it wrote, clear errors on bad files,
bilinear interpolation against its definition, and the committed SC1095 / SC1094 R8
tables against thin-airfoil theory with Prandtl-Glauert at small angles."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from rotor_sim.airfoil_tables import (
    AirfoilTable,
    C81Error,
    CoefficientTable,
    bilinear,
    read_c81,
    write_c81,
)
from rotor_sim.baseline import config_dir

ROOT = Path(__file__).resolve().parent.parent
TABLES = ("sc1095", "sc1094r8")
ALPHA = np.concatenate([[-180.0], np.arange(-20.0, 20.5, 2.0), [90.0, 180.0]])
MACH = np.array([0.0, 0.3, 0.5, 0.7, 0.8, 0.9])


def _table(seed=0, n_mach=MACH.size):
    rng = np.random.default_rng(seed)
    mach = MACH[:n_mach]
    vals = [np.round(rng.uniform(-1.5, 1.5, (ALPHA.size, mach.size)), 4) for _ in range(3)]
    return AirfoilTable("TEST 12", *(CoefficientTable(ALPHA, mach, v) for v in vals))


@pytest.mark.parametrize("n_mach", [6, 2])
def test_reader_round_trips_a_written_table(tmp_path, n_mach):
    """Rows longer and shorter than the nine values of a C81 line; 4-decimal fields."""
    t = _table(1, n_mach)
    path = tmp_path / "t.c81"
    write_c81(t, path, comments=["provenance line"])
    back = read_c81(path)
    assert back.name == "TEST 12"
    for a, b in ((t.cl, back.cl), (t.cd, back.cd), (t.cm, back.cm)):
        np.testing.assert_allclose(b.alpha_deg, a.alpha_deg, atol=5e-3)
        np.testing.assert_allclose(b.mach, a.mach, atol=5e-5)
        np.testing.assert_allclose(b.values, a.values, atol=5e-5)


def _written(tmp_path, edit):
    path = tmp_path / "bad.c81"
    write_c81(_table(2), path)
    lines = path.read_text().splitlines()
    edit(lines)
    path.write_text("\n".join(lines) + "\n")
    return path


def _swap_first_angles(lines):
    # the lift table's first two angle rows (one Mach line, then one line per row)
    a, b = lines[2], lines[3]
    lines[2], lines[3] = b, a


@pytest.mark.parametrize("edit, line, words", [
    (lambda ls: ls.__setitem__(0, ls[0][:30] + "x6" + ls[0][32:]), 1, "not a count"),
    (lambda ls: ls.__setitem__(2, ls[2][:14] + "  abc  " + ls[2][21:]), 3, "not a number"),
    (_swap_first_angles, 2, "strictly increasing"),
    (lambda ls: ls.__delitem__(slice(-3, None)), None, "ends inside a table"),
])
def test_bad_tables_are_refused_naming_the_file_and_line(tmp_path, edit, line, words):
    path = _written(tmp_path, edit)
    with pytest.raises(C81Error) as exc:
        read_c81(path)
    msg = str(exc.value)
    assert str(path) in msg and words in msg
    if line is not None:
        assert f"{path}:{line}:" in msg


def test_tables_must_span_all_angles():
    with pytest.raises(C81Error, match="span -180..180"):
        CoefficientTable(np.array([-20.0, 20.0]), np.array([0.0, 0.5]), np.zeros((2, 2)))


def test_bilinear_is_exact_at_nodes_and_linear_between():
    t = _table(3).cl
    a, m = np.meshgrid(t.alpha_deg[:-1], t.mach, indexing="ij")
    v, _, _ = bilinear(t, np.deg2rad(a), m)
    np.testing.assert_allclose(v, t.values[:-1], atol=1e-12)
    # the middle of a cell is the mean of its corners; derivatives by differences
    i, j = 5, 2
    am = 0.5 * (t.alpha_deg[i] + t.alpha_deg[i + 1])
    mm = 0.5 * (t.mach[j] + t.mach[j + 1])
    v, d_a, d_m = bilinear(t, np.deg2rad(am), mm)
    assert float(v) == pytest.approx(t.values[i:i + 2, j:j + 2].mean(), abs=1e-12)
    h = 1e-6
    ar = np.deg2rad(am)
    fd_a = (bilinear(t, ar + h, mm)[0] - bilinear(t, ar - h, mm)[0]) / (2 * h)
    fd_m = (bilinear(t, ar, mm + h)[0] - bilinear(t, ar, mm - h)[0]) / (2 * h)
    assert float(d_a) == pytest.approx(float(fd_a), rel=1e-6)
    assert float(d_m) == pytest.approx(float(fd_m), rel=1e-6)
    # held beyond the Mach axis: constant, zero Mach derivative; angles wrap by 360 deg
    v_hi, _, d_hi = bilinear(t, 0.1, 1.5)
    assert float(v_hi) == pytest.approx(float(bilinear(t, 0.1, t.mach[-1])[0]), abs=1e-12)
    assert float(d_hi) == 0.0
    assert float(bilinear(t, 0.1 + 2 * np.pi, 0.4)[0]) == pytest.approx(
        float(bilinear(t, 0.1, 0.4)[0]), abs=1e-12)


@pytest.fixture(scope="module", params=TABLES)
def committed(request):
    return read_c81(config_dir() / "airfoils" / f"{request.param}.c81")


#: thin-airfoil lift slope 2 pi / beta: XFoil-type viscous results for 9-10 % thick
#: sections lie a few per cent above it (thickness) and below (boundary layer); the
#: committed tables are held to 10 %
SLOPE_TOLERANCE = 0.10


@pytest.mark.parametrize("mach", [0.0, 0.3, 0.5, 0.6])
def test_small_angle_lift_slope_is_thin_airfoil_with_prandtl_glauert(committed, mach):
    h = np.deg2rad(2.0)
    slope = (bilinear(committed.cl, h, mach)[0] - bilinear(committed.cl, -h, mach)[0]) / (2 * h)
    assert float(slope) == pytest.approx(2 * np.pi / np.sqrt(1 - mach ** 2),
                                         rel=SLOPE_TOLERANCE)


def test_moments_about_the_quarter_chord_are_small_at_low_mach(committed):
    """Quarter chord = aerodynamic centre of thin-airfoil theory: at small angles the
    moment slope is within 2 % chord of it (|dCm/dCl| < 0.02) and Cm0 is a cambered
    section's few hundredths (SC1095 0.8 % camber, SC1094 R8 2.1 %)."""
    a = np.deg2rad(np.array([-4.0, 4.0]))
    cm = bilinear(committed.cm, a, 0.3)[0]
    cl = bilinear(committed.cl, a, 0.3)[0]
    assert abs((cm[1] - cm[0]) / (cl[1] - cl[0])) < 0.02
    assert abs(float(bilinear(committed.cm, 0.0, 0.3)[0])) < 0.03


def test_the_transonic_model_breaks_the_moment_and_raises_the_drag(committed):
    """Above drag divergence (Korn: about 0.77 at zero lift for t/c 0.095) the drag rises
    (Lock) and the moment at positive lift turns nose down (the aft-moving centre)."""
    a = np.deg2rad(2.0)
    cd = {m: float(bilinear(committed.cd, a, m)[0]) for m in (0.5, 0.9)}
    cm = {m: float(bilinear(committed.cm, a, m)[0]) for m in (0.6, 0.9)}
    assert cd[0.9] > 5 * cd[0.5]
    assert cm[0.9] < cm[0.6] - 0.03


def _load_tool():
    spec = importlib.util.spec_from_file_location("make_airfoil_tables",
                                                  ROOT / "tools" / "make_airfoil_tables.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["make_airfoil_tables"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_flat_plate_model_of_the_tool():
    """The post-stall model (needs no solver): normal force only, centre of pressure at
    mid-chord at 90 deg and at the 3/4 chord at 180 deg."""
    tool = _load_tool()
    cl, cd, cm = tool.flat_plate(np.deg2rad(np.array([90.0, 180.0, 45.0])), 0.01)
    assert cl[0] == pytest.approx(0.0, abs=1e-12) and cd[0] == pytest.approx(tool.CD_90 + 0.01)
    assert cm[0] == pytest.approx(-0.25 * tool.CD_90)
    assert cl[1] == pytest.approx(0.0, abs=1e-12) and cm[1] == pytest.approx(0.0, abs=1e-12)
    assert cl[2] == pytest.approx(cd[2] - 0.01)            # lift = drag at 45 deg


def test_the_tool_regenerates_the_committed_tables(tmp_path):
    """The generator tool against the committed tables. It needs NeuralFoil and AeroSandbox,
    which only the tool uses (not project requirements): skipped where they are not
    installed; the committed tables are checked against thin-airfoil theory above."""
    why = "the table generator's solver is not installed (tool-only dependency)"
    pytest.importorskip("neuralfoil", reason=why)
    pytest.importorskip("aerosandbox", reason=why)
    tool = _load_tool()
    assert tool.main(["--out", str(tmp_path)]) == 0
    for name in TABLES:
        new = read_c81(tmp_path / f"{name}.c81")
        old = read_c81(config_dir() / "airfoils" / f"{name}.c81")
        for a, b in ((new.cl, old.cl), (new.cd, old.cd), (new.cm, old.cm)):
            np.testing.assert_allclose(a.values, b.values, atol=2e-4)
