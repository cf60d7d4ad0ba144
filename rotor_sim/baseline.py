"""The paper's SH-60-like baseline rotor, built from ``config/sh60_rotor.yaml``.

Where the paper gives only totals (blade mass, Lock number) the spanwise distributions
come from the UH-60A sectional properties shipped in ``config/``; the choices and their
reasons live in the YAML file and the README.
"""
from __future__ import annotations

import dataclasses
import functools
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from . import units
from .blade import Airfoil, BladeDefinition, PointMass, SectionTable
from .install_paths import share_dirs


def config_dir() -> Path:
    """Locate the package's ``config/`` directory.

    Order: ``$SH60_ROTOR_CONFIG``; the source tree (editable installs, tests); the
    installed share directory (``<prefix>/share/sh60_rotor/config``, pip or colcon).
    """
    candidates = []
    if os.environ.get("SH60_ROTOR_CONFIG"):
        candidates.append(Path(os.environ["SH60_ROTOR_CONFIG"]))
    candidates += share_dirs("config")
    for c in candidates:
        if (c / "sh60_rotor.yaml").is_file():
            return c
    raise FileNotFoundError(
        "sh60_rotor config directory not found; looked in: "
        + ", ".join(str(c) for c in candidates)
        + " (set SH60_ROTOR_CONFIG to the folder holding sh60_rotor.yaml)")


def rotor_config_files() -> list[Path]:
    """The rotor configuration files of :func:`config_dir` (blade data, structure, ...;
    not the fault or parameter files): what a cache of a solved rotor is keyed on."""
    try:
        return sorted(p for p in config_dir().iterdir() if p.suffix in (".yaml", ".csv")
                      and not p.name.startswith(("fault_", "params_")))
    except FileNotFoundError:
        return []


@functools.cache
def load_config(path: str | None = None) -> dict:
    p = Path(path) if path else config_dir() / "sh60_rotor.yaml"
    with open(p) as f:
        cfg = yaml.safe_load(f)
    # YAML 1.1 reads "4.8e4" as a string: coerce numeric-looking strings
    for section in cfg.values():
        for key, val in section.items():
            if isinstance(val, str):
                try:
                    section[key] = float(val)
                except ValueError:
                    pass
    return cfg


def load_yeo_table(path: Path) -> dict:
    """Read the UH-60A sectional-property CSV (comment lines start with ``#``)."""
    text = "".join(line for line in open(path) if not line.startswith("#"))
    data = np.genfromtxt(io.StringIO(text), delimiter=",", names=True)
    return {name: np.asarray(data[name], dtype=float) for name in data.dtype.names or ()}


@dataclass(frozen=True)
class Aircraft:
    """Airframe data the coupled trim needs (SI)."""

    weight_n: float
    fuselage_drag_area_m2: float
    hub_height_above_cg_m: float
    cg_forward_of_hub_m: float
    tail_rotor_arm_m: float
    tail_rotor_height_m: float


@dataclass(frozen=True)
class RotorDefinition:
    """A rotor: blades (may all differ) plus rotor-level constants (SI)."""

    blades: tuple
    tip_speed_m_s: float
    solidity: float
    speed_of_sound_m_s: float

    @property
    def number_of_blades(self) -> int:
        return len(self.blades)

    @property
    def radius_m(self) -> float:
        return self.blades[0].radius_m

    @property
    def rotor_speed_rad_s(self) -> float:
        return self.tip_speed_m_s / self.radius_m

    @property
    def disk_area_m2(self) -> float:
        return np.pi * self.radius_m ** 2

    def with_blades(self, blades) -> RotorDefinition:
        return dataclasses.replace(self, blades=tuple(blades))


#: pitch-link stiffness a configuration may set (N m/rad): the harmonic-balance trim converges
#: over the whole flight box (mu 0-0.4 x C_T/sigma 0.05-0.15) from 1.5e4 (torsion 1 near
#: 2.4 /rev) to 1e9 (a rigid control system); 1.0e4 fails at mu 0.4, C_T/sigma 0.05
#: (measured 2026-12-22; test_range_ends.py)
PITCH_LINK_STIFFNESS_RANGE_N_M_RAD = (1.5e4, 1.0e9)


def baseline_blade(cfg: dict | None = None) -> BladeDefinition:
    """The paper's baseline blade with UH-60A spanwise distributions.

    ``ValueError`` naming the accepted range when the configuration's pitch-link stiffness
    is outside :data:`PITCH_LINK_STIFFNESS_RANGE_N_M_RAD`.
    """
    cfg = cfg or load_config()
    p, c = cfg["paper"], cfg["chosen"]
    k_pl = float(c["pitch_link_stiffness_n_m_rad"])
    lo, hi = PITCH_LINK_STIFFNESS_RANGE_N_M_RAD
    if not (np.isfinite(k_pl) and lo <= k_pl <= hi):
        raise ValueError(f"chosen.pitch_link_stiffness_n_m_rad must be within [{lo:g}, {hi:g}] "
                         f"N m/rad (where the trim converges over the flight envelope), "
                         f"got {c['pitch_link_stiffness_n_m_rad']}")
    radius = p["radius_ft"] * units.FT_M
    hinge = p["hinge_offset_in"] * units.IN_M
    chord = p["chord_in"] * units.IN_M
    yeo = load_yeo_table(config_dir() / c["sectional_properties_file"])
    r = yeo["r_over_R"] * radius
    # hold the cuff properties (second station) down to the hinge
    r = np.concatenate([[hinge], r[1:]])
    idx = np.concatenate([[1], np.arange(1, len(yeo["r_m"]))])
    i2, i3 = yeo["I_2_kg_m"][idx], yeo["I_3_kg_m"][idx]
    sections = SectionTable(
        radius_m=r,
        mass_kg_m=yeo["mass_kg_per_m"][idx],
        ei_flap_n_m2=yeo["EI_flap_Nm2"][idx],
        ei_lag_n_m2=yeo["EI_lag_Nm2"][idx],
        gj_n_m2=yeo["GJ_Nm2"][idx],
        i_polar_kg_m=yeo["I_polar_kg_m"][idx],
        i_prop_kg_m=i3 - i2,
        cg_offset_m=c["cg_offset_sign"] * yeo["x_cg_m"][idx],
    )
    w_tip = p["tip_balance_weight_lb"] * units.LB_KG
    off = p["tip_balance_weight_offset_chords"] * chord
    # the paper places the weights about the quarter chord, x_ac forward of the elastic axis
    x_ac = c["aerodynamic_centre_offset_chords"] * chord
    weights = (PointMass(radius, w_tip, x_ac + off, "fwd tip balance weight"),
               PointMass(radius, w_tip, x_ac - off, "aft tip balance weight"))
    blade = BladeDefinition(
        radius_m=radius, hinge_offset_m=hinge, chord_m=chord,
        linear_twist_rad=np.deg2rad(p["linear_twist_deg"]),
        sections=sections,
        airfoil=Airfoil(p["lift_slope_per_rad"], p["cd0"], p["cd2_per_rad2"], p["cm0"],
                        c["aerodynamic_centre_offset_chords"]),
        root_cutout_m=c["root_cutout_over_r"] * radius,
        point_masses=weights,
        pitch_link_stiffness_n_m_rad=k_pl,
        pitch_horn_arm_m=c["pitch_horn_arm_m"],
        lag_damper_n_m_s_rad=c["lag_damper_n_m_s_rad"],
        lag_damper_arm_m=c["lag_damper_arm_m"],
        structural_damping_ratio=c["structural_damping_ratio"],
        reference_pitch_rad=np.deg2rad(c["reference_pitch_deg"]),
        name="baseline",
    )
    # scale mass so that structure + balance weights = the paper's blade mass
    target = p["blade_mass_lb"] * units.LB_KG - 2 * w_tip
    factor = target / blade.structural_mass_kg()
    return dataclasses.replace(blade, sections=sections.scaled(mass_factor=factor))


def baseline_rotor(cfg: dict | None = None) -> RotorDefinition:
    cfg = cfg or load_config()
    p, c = cfg["paper"], cfg["chosen"]
    blade = baseline_blade(cfg)
    return RotorDefinition(
        blades=tuple(dataclasses.replace(blade, name=f"blade_{k + 1}")
                     for k in range(p["number_of_blades"])),
        tip_speed_m_s=p["tip_speed_ft_s"] * units.FT_M,
        solidity=p["solidity"],
        speed_of_sound_m_s=c["speed_of_sound_m_s"],
    )


def baseline_aircraft(cfg: dict | None = None) -> Aircraft:
    cfg = cfg or load_config()
    p, c = cfg["paper"], cfg["chosen"]
    return Aircraft(
        weight_n=p["weight_lb"] * units.LBF_N,
        fuselage_drag_area_m2=c["fuselage_drag_area_ft2"] * units.FT_M ** 2,
        hub_height_above_cg_m=c["hub_height_above_cg_m"],
        cg_forward_of_hub_m=c["cg_forward_of_hub_m"],
        tail_rotor_arm_m=c["tail_rotor_arm_m"],
        tail_rotor_height_m=c["tail_rotor_height_m"],
    )


def lock_number(blade: BladeDefinition, density_kg_m3: float) -> float:
    """gamma = rho a c R^4 / I_beta."""
    return (density_kg_m3 * blade.airfoil.lift_slope_per_rad * blade.chord_m
            * blade.radius_m ** 4 / blade.flap_inertia_kg_m2())
