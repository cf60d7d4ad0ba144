"""Generate the C81 airfoil tables of config/airfoils/ (SC1095, SC1094 R8).

Not needed at run time or by CI: the tables are committed. Needs NeuralFoil and
AeroSandbox, which are not project requirements::

    .venv/bin/pip install neuralfoil aerosandbox
    .venv/bin/python tools/make_airfoil_tables.py [--out config/airfoils]

What each part of a table is (the same text goes into each file's header):

* **Coordinates**: the UIUC airfoil database as bundled with AeroSandbox
  (``asb.Airfoil("sc1095")``: "SIKORSKY SC1095 AIRFOIL", ``"sc1094r8"``: "SIKORSKY SC1094
  R8 AIRFOIL"); no trim-tab deflection.
* **Computed, incompressible**: lift, drag and quarter-chord moment from NeuralFoil
  (Sharpe & Hansman, "NeuralFoil: An Airfoil Aerodynamics Analysis Tool Using
  Physics-Informed Machine Learning", 2025; a surrogate trained on XFoil, viscous and
  incompressible) at ``REYNOLDS`` with free transition (``n_crit`` 9), for
  ``|alpha| <= ALPHA_ATTACHED_DEG``.
* **Modelled, post-stall and reversed flow**: a flat plate in normal-force form,
  ``Cn = CD_90 sin(alpha)``, ``Cl = Cn cos(alpha)``, ``Cd = Cn sin(alpha) + Cd(0)``, the
  centre of pressure moving from the quarter chord at small angles to mid-chord at 90 deg
  and to the 3/4 chord at 180 deg (the wind then meets the trailing edge),
  ``Cm_c/4 = -Cn (x_cp - 1/4)``, ``CD_90 = 1.98`` (flat plate normal to the flow, Hoerner,
  *Fluid-Dynamic Drag*, 1965, Ch. 3), blended into the computed polar by a cosine weight
  between ``ALPHA_ATTACHED_DEG`` and ``ALPHA_SEPARATED_DEG``.
* **Modelled, compressibility below drag divergence**: Prandtl-Glauert, ``Cl / beta`` and
  ``Cm / beta`` with ``beta = sqrt(1 - M^2)`` (the attached part only: the flat-plate part
  is not scaled), the factor held at the drag-divergence Mach number above it.
* **Modelled, transonic**: drag-divergence Mach number from the Korn equation
  ``M_dd = kappa_A - t/c - |Cl| / 10`` with ``kappa_A = 0.87`` for a conventional
  (non-supercritical) section, and the wave drag from Lock's fourth-power law
  ``Cd_w = 20 (M - M_cr)^4`` above ``M_cr = M_dd - (0.1 / 80)^(1/3)`` (both as given by
  W. H. Mason, *Configuration Aerodynamics*, Virginia Tech, ch. 7, "Transonic
  aerodynamics of airfoils and wings"). The Mach-tuck moment break: above ``M_dd`` the
  centre of pressure of the lift moves aft linearly in Mach number from the quarter chord
  at ``M_dd`` to mid-chord at ``M = 1`` (mid-chord: the aerodynamic centre of linearised
  supersonic (Ackeret) thin-airfoil theory, e.g. Anderson, *Fundamentals of
  Aerodynamics*, sec. 12.3), ``dCm = -(1/4) Cl (M - M_dd) / (1 - M_dd)``; the linear path
  between the two ends is the model's assumption, not a measurement.
* The Mach-number dependence of the stall angle and of the maximum lift is not modelled
  (the computed incompressible stall holds at every Mach number).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from rotor_sim.airfoil_tables import AirfoilTable, CoefficientTable, write_c81

#: Reynolds number of the tables: the UH-60A blade (chord 0.53 m) at 0.75 R in hover,
#: 0.75 x 221 m/s x 0.53 m / 1.46e-5 m^2/s = 6.0e6 (sea-level kinematic viscosity); the
#: tip is at 8e6 and the retreating blade at mu 0.3 at about 3e6
REYNOLDS = 6.0e6
#: flat-plate normal-force coefficient (Hoerner 1965, ch. 3: 1.98 for a 2-D plate)
CD_90 = 1.98
#: the computed polar up to here, the flat plate from ALPHA_SEPARATED_DEG
ALPHA_ATTACHED_DEG = 18.0
ALPHA_SEPARATED_DEG = 30.0
#: Korn's airfoil technology factor for a conventional section (Mason, ch. 7)
KORN_KAPPA = 0.87
#: Lock's fourth-power law: Cd_w = LOCK_K (M - M_cr)^4, with M_cr where its slope reaches
#: 0.1 at M_dd (the definition of M_dd): M_cr = M_dd - (0.1 / (4 LOCK_K))^(1/3)
LOCK_K = 20.0
MACH = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9,
                 0.95, 1.0])
ALPHA_DEG = np.concatenate([np.arange(-180.0, -30.0, 10.0), np.arange(-30.0, -20.0, 2.0),
                            np.arange(-20.0, 20.0, 1.0), np.arange(20.0, 30.0, 2.0),
                            np.arange(30.0, 180.1, 10.0)])
#: (file stem, UIUC name, the name in the C81 header)
SECTIONS = (("sc1095", "sc1095", "SC1095"), ("sc1094r8", "sc1094r8", "SC1094 R8"))


def flat_plate(alpha_rad, cd_min):
    """Flat-plate (Cl, Cd, Cm_c/4) in normal-force form (see the module text)."""
    cn = CD_90 * np.sin(alpha_rad)
    s = np.abs(np.sin(alpha_rad))
    x_cp = np.where(np.abs(alpha_rad) <= np.pi / 2, 0.25 + 0.25 * s, 0.75 - 0.25 * s)
    return cn * np.cos(alpha_rad), cn * np.sin(alpha_rad) + cd_min, -cn * (x_cp - 0.25)


def incompressible(airfoil, alpha_deg):
    """The attached-flow polar blended into the flat plate: (cl, cd, cm, attached weight)."""
    import neuralfoil as nf

    inside = np.abs(alpha_deg) <= ALPHA_SEPARATED_DEG
    a_in = alpha_deg[inside]
    r = nf.get_aero_from_airfoil(airfoil, alpha=a_in, Re=REYNOLDS, model_size="xxxlarge")
    cd_min = float(np.min(r["CD"]))
    fp = flat_plate(np.deg2rad(alpha_deg), cd_min)
    x = np.clip((np.abs(alpha_deg) - ALPHA_ATTACHED_DEG)
                / (ALPHA_SEPARATED_DEG - ALPHA_ATTACHED_DEG), 0.0, 1.0)
    w = 0.5 * (1.0 + np.cos(np.pi * x))            # 1 attached, 0 separated
    out = []
    for k, key in enumerate(("CL", "CD", "CM")):
        v = fp[k].copy()
        v[inside] = w[inside] * r[key] + (1.0 - w[inside]) * fp[k][inside]
        out.append(v)
    return (*out, w, fp)


def tables(airfoil, name):
    """The (alpha, Mach) tables of one section (see the module text)."""
    cl0, cd0, cm0, w, fp = incompressible(airfoil, ALPHA_DEG)
    t_c = float(airfoil.max_thickness())
    cl = np.empty((ALPHA_DEG.size, MACH.size))
    cd, cm = np.empty_like(cl), np.empty_like(cl)
    for j, m in enumerate(MACH):
        # drag divergence at this lift (the Korn equation with the incompressible lift
        # scaled to this Mach number; one fixed-point pass is enough at 1/10 sensitivity)
        beta = np.sqrt(1.0 - min(m, KORN_KAPPA - t_c) ** 2)
        m_dd = KORN_KAPPA - t_c - np.abs(cl0 / beta) / 10.0
        beta = np.sqrt(1.0 - np.minimum(m, m_dd) ** 2)
        att_cl = (cl0 - fp[0]) / beta             # the attached part (weighted), scaled
        att_cm = (cm0 - fp[2]) / beta
        cl[:, j] = fp[0] + att_cl
        m_cr = m_dd - (0.1 / (4.0 * LOCK_K)) ** (1.0 / 3.0)
        cd[:, j] = cd0 + np.where(m > m_cr, LOCK_K * np.maximum(m - m_cr, 0.0) ** 4, 0.0)
        tuck = np.clip((m - m_dd) / (1.0 - m_dd), 0.0, 1.0)
        cm[:, j] = fp[2] + att_cm - 0.25 * tuck * att_cl
    cd = np.minimum(cd, 9.9999)
    return AirfoilTable(name, *(CoefficientTable(ALPHA_DEG, MACH, v) for v in (cl, cd, cm)))


def header(uiuc: str, t_c: float) -> list[str]:
    doc = (__doc__ or "").split("What each part of a table is", 1)[1]
    body = [ln.strip() for ln in doc.splitlines()[2:]]
    return ([f"{uiuc}: generated by tools/make_airfoil_tables.py; t/c = {t_c:.4f}; "
             f"Reynolds number {REYNOLDS:.2g}; angles in deg, coefficients about the "
             "quarter chord, nose-up moment positive."] + body)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent
                                         / "config" / "airfoils"))
    a = ap.parse_args(argv)
    import aerosandbox as asb

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    for stem, uiuc, name in SECTIONS:
        airfoil = asb.Airfoil(uiuc)
        table = tables(airfoil, name)
        path = out / f"{stem}.c81"
        write_c81(table, path, comments=header(uiuc, float(airfoil.max_thickness())))
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
