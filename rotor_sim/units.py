"""Unit conversions between SI (used everywhere inside) and the paper's units.

The paper reports tip deflections in inches, angles in degrees, forces in pounds (force)
and moments in pound-inches. Only reporting code converts; the physics is SI throughout.
"""
import math

FT_M = 0.3048
IN_M = 0.0254
LB_KG = 0.45359237           # pound (mass)
LBF_N = 4.4482216152605      # pound (force)
LBF_IN_NM = LBF_N * IN_M     # pound-inch
DEG_RAD = math.pi / 180.0
G_M_S2 = 9.80665

#: SI -> paper-unit factors for each physical kind used in reports.
TO_PAPER = {
    "length": 1.0 / IN_M,        # m -> in
    "angle": 1.0 / DEG_RAD,      # rad -> deg
    "force": 1.0 / LBF_N,        # N -> lb
    "moment": 1.0 / LBF_IN_NM,   # N m -> lb-in
}
PAPER_UNIT = {"length": "in", "angle": "deg", "force": "lb", "moment": "lb-in"}
SI_UNIT = {"length": "m", "angle": "rad", "force": "N", "moment": "N m"}
