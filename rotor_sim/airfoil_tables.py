"""Airfoil coefficient tables in the C81 format: read, validate, write, interpolate.

The C81 format (the industry's airfoil-table format, after the Bell C81 rotor code; the
layout used by CAMRAD and most comprehensive analyses) is fixed-width text:

* line 1: the airfoil name in columns 1-30, then six 2-column integers
  ``ML NL MD ND MM NM``: the number of Mach numbers and of angles of attack of the lift,
  drag and moment tables;
* then the lift, drag and moment tables in that order, each: its Mach numbers in 7-column
  fields after 7 blank columns, then one row per angle of attack (deg, columns 1-7)
  followed by the coefficients at each Mach number (7 columns each). A row holds at most
  nine values after its first 7 columns; longer rows continue on the next line after 7
  blank columns.

Lines starting with ``#`` before the header are a comment block (the provenance of the
table); a standard C81 reader that does not know them must be given the file without
them (:func:`write_c81` ``comments=()``).

Interpolation is bilinear in (angle of attack, Mach number), vectorised over any array
shape; angles wrap to [-180, 180) deg and Mach numbers are held at the table's ends (the
coefficients are constant beyond them, their Mach derivative zero).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: width of one C81 field (columns)
FIELD = 7
#: values per line after the 7-column lead field
PER_LINE = 9
#: the three coefficient tables of a C81 file, in file order
COEFFICIENTS = ("cl", "cd", "cm")


class C81Error(ValueError):
    """A C81 file that cannot be read: the message names the file and the line."""


@dataclass(frozen=True)
class CoefficientTable:
    """One coefficient against angle of attack and Mach number.

    ``alpha_deg`` (n_a,) and ``mach`` (n_m,) strictly increasing; ``values`` (n_a, n_m).
    """

    alpha_deg: np.ndarray
    mach: np.ndarray
    values: np.ndarray

    def __post_init__(self):
        check_table(self.alpha_deg, self.mach, self.values)

    def resampled(self, alpha_deg, mach) -> CoefficientTable:
        """The table on other axes (bilinear; exact on a superset of the axes)."""
        a, m = np.meshgrid(np.asarray(alpha_deg, float), np.asarray(mach, float),
                           indexing="ij")
        return CoefficientTable(np.asarray(alpha_deg, float), np.asarray(mach, float),
                                bilinear(self, np.deg2rad(a), m)[0])


@dataclass(frozen=True)
class AirfoilTable:
    """Lift, drag and quarter-chord moment tables of one airfoil section."""

    name: str
    cl: CoefficientTable
    cd: CoefficientTable
    cm: CoefficientTable


def check_table(alpha_deg, mach, values, where="table"):
    """Raise :class:`C81Error` unless the axes are strictly increasing and finite, the
    angles span -180..180 deg, the Mach numbers are within [0, 3] and ``values`` is finite
    with shape ``(len(alpha_deg), len(mach))``."""
    alpha_deg, mach, values = (np.asarray(x, dtype=float) for x in (alpha_deg, mach, values))
    for name, ax in (("angle of attack", alpha_deg), ("Mach number", mach)):
        if ax.ndim != 1 or ax.size < 2:
            raise C81Error(f"{where}: the {name} axis needs at least 2 values, got {ax.size}")
        if not np.all(np.isfinite(ax)) or np.any(np.diff(ax) <= 0.0):
            raise C81Error(f"{where}: the {name} axis must be finite and strictly "
                           f"increasing, got {ax.tolist()}")
    if alpha_deg[0] > -180.0 or alpha_deg[-1] < 180.0:
        raise C81Error(f"{where}: the angles of attack must span -180..180 deg, got "
                       f"{alpha_deg[0]:g}..{alpha_deg[-1]:g}")
    if mach[0] < 0.0 or mach[-1] > 3.0:
        raise C81Error(f"{where}: Mach numbers must lie within 0..3, got "
                       f"{mach[0]:g}..{mach[-1]:g}")
    if values.shape != (alpha_deg.size, mach.size):
        raise C81Error(f"{where}: {values.shape} values for {alpha_deg.size} angles x "
                       f"{mach.size} Mach numbers")
    if not np.all(np.isfinite(values)):
        raise C81Error(f"{where}: non-finite coefficients")


def _fields(text: str, n: int, path, lineno: int) -> list[float]:
    out = []
    for k in range(n):
        chunk = text[k * FIELD:(k + 1) * FIELD].strip()
        try:
            out.append(float(chunk))
        except ValueError:
            raise C81Error(f"{path}:{lineno}: field {k + 1} {chunk!r} is not a number "
                           f"(C81 fields are {FIELD} columns wide)") from None
    return out


def _read_row(lines, pos, n_values, lead, path):
    """One table row: the lead field (or 7 blanks) then ``n_values`` values over as many
    lines as needed. Returns ``(lead value or None, values, next position)``."""
    values: list[float] = []
    lead_value = None
    first = True
    while len(values) < n_values:
        if pos >= len(lines):
            raise C81Error(f"{path}:{pos + 1}: the file ends inside a table "
                           f"({len(values)} of {n_values} values read)")
        line = lines[pos].rstrip("\n")
        if first and lead:
            lead_value = _fields(line[:FIELD], 1, path, pos + 1)[0]
        elif line[:FIELD].strip():
            raise C81Error(f"{path}:{pos + 1}: columns 1-{FIELD} must be blank on a "
                           "Mach-number line or a continuation line")
        take = min(PER_LINE, n_values - len(values))
        body = line[FIELD:].ljust(take * FIELD)
        values += _fields(body, take, path, pos + 1)
        pos += 1
        first = False
    return lead_value, values, pos


def read_c81(path) -> AirfoilTable:
    """Read a C81 airfoil table file.

    Parameters
    ----------
    path : str or Path
        The file. ``#`` comment lines may precede the header.

    Returns
    -------
    AirfoilTable

    Raises
    ------
    C81Error
        The file cannot be parsed or a table is invalid; the message names the file and
        the line.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="ascii").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise C81Error(f"{path}: cannot read the C81 table ({exc})") from None
    pos = 0
    while pos < len(lines) and lines[pos].startswith("#"):
        pos += 1
    if pos >= len(lines):
        raise C81Error(f"{path}: no C81 header line")
    head = lines[pos]
    name = head[:30].strip()
    counts = []
    for k in range(6):
        chunk = head[30 + 2 * k:32 + 2 * k].strip()
        if not chunk.isdigit():
            raise C81Error(f"{path}:{pos + 1}: header column {31 + 2 * k}-{32 + 2 * k} "
                           f"{chunk!r} is not a count (the header is the name in columns "
                           "1-30 then ML NL MD ND MM NM, 2 columns each)")
        counts.append(int(chunk))
    pos += 1
    tables = []
    for k, coef in enumerate(COEFFICIENTS):
        n_m, n_a = counts[2 * k], counts[2 * k + 1]
        start = pos
        _, mach, pos = _read_row(lines, pos, n_m, False, path)
        alpha, rows = [], []
        for _ in range(n_a):
            a, vals, pos = _read_row(lines, pos, n_m, True, path)
            alpha.append(a)
            rows.append(vals)
        try:
            check_table(alpha, mach, rows, where=f"{path}:{start + 1}: the {coef} table")
        except C81Error:
            raise
        tables.append(CoefficientTable(np.array(alpha), np.array(mach), np.array(rows)))
    if any(line.strip() for line in lines[pos:]):
        raise C81Error(f"{path}:{pos + 1}: text after the moment table")
    return AirfoilTable(name, *tables)


def _format_value(v: float) -> str:
    s = f"{v:7.4f}"
    if len(s) > FIELD:
        s = f"{v:7.2f}"
    if len(s) > FIELD:
        raise ValueError(f"{v!r} does not fit a {FIELD}-column C81 field")
    return s


def _row_lines(lead: str, values) -> list[str]:
    vals = [_format_value(v) for v in values]
    out = []
    for k in range(0, len(vals), PER_LINE):
        out.append((lead if k == 0 else " " * FIELD) + "".join(vals[k:k + PER_LINE]))
    return out


def write_c81(table: AirfoilTable, path, comments=()) -> None:
    """Write ``table`` as a C81 file (coefficients to 4 decimals, angles to 2).

    Parameters
    ----------
    table : AirfoilTable
    path : str or Path
    comments : iterable of str
        Lines written first, each prefixed with ``# `` (the provenance).
    """
    if len(table.name) > 30:
        raise ValueError(f"the airfoil name {table.name!r} is longer than 30 characters")
    head = f"{table.name:<30}"
    for t in (table.cl, table.cd, table.cm):
        if t.mach.size > 99 or t.alpha_deg.size > 99:
            raise ValueError("a C81 table holds at most 99 Mach numbers and 99 angles")
        head += f"{t.mach.size:2d}{t.alpha_deg.size:2d}"
    lines = [f"# {c}".rstrip() for c in comments] + [head]
    for t in (table.cl, table.cd, table.cm):
        lines += _row_lines(" " * FIELD, t.mach)
        for a, row in zip(t.alpha_deg, t.values):
            lines += _row_lines(f"{a:7.2f}", row)
    Path(path).write_text("\n".join(lines) + "\n", encoding="ascii")


def _cells(axis, x):
    """Cell index and fraction of ``x`` on a strictly increasing ``axis`` (held at the
    ends: fraction clipped to [0, 1]) and whether ``x`` lies inside the axis."""
    i = np.clip(np.searchsorted(axis, x, side="right") - 1, 0, axis.size - 2)
    width = axis[i + 1] - axis[i]
    t = (x - axis[i]) / width
    inside = (t >= 0.0) & (t <= 1.0)
    return i, np.clip(t, 0.0, 1.0), width, inside


def wrap_alpha_deg(alpha_rad):
    """Angle of attack in degrees wrapped to [-180, 180)."""
    a = np.rad2deg(alpha_rad)
    return a - 360.0 * np.floor((a + 180.0) / 360.0)


def bilinear(table: CoefficientTable, alpha_rad, mach):
    """Bilinear interpolation of ``table`` and its derivatives.

    Parameters
    ----------
    table : CoefficientTable
    alpha_rad, mach : array_like
        Angle of attack (rad, any value: wrapped) and Mach number, broadcast together.

    Returns
    -------
    value, d_dalpha_per_rad, d_dmach : ndarray
        The coefficient and its derivatives against the angle (per rad) and the Mach number
        (zero beyond the Mach axis, where the coefficient is held).
    """
    a_deg = wrap_alpha_deg(np.asarray(alpha_rad, dtype=float))
    a_deg, mach = np.broadcast_arrays(a_deg, np.asarray(mach, dtype=float))
    i, t, da, _ = _cells(table.alpha_deg, a_deg)
    j, s, dm, inside_m = _cells(table.mach, mach)
    v = table.values
    n_m = table.mach.size
    flat = v.ravel()
    k = i * n_m + j
    f00, f01 = flat[k], flat[k + 1]
    f10, f11 = flat[k + n_m], flat[k + n_m + 1]
    lo = f00 + s * (f01 - f00)
    hi = f10 + s * (f11 - f10)
    value = lo + t * (hi - lo)
    d_da = (hi - lo) / da * (180.0 / np.pi)
    d_dm = np.where(inside_m, ((f01 - f00) + t * ((f11 - f10) - (f01 - f00))) / dm, 0.0)
    return value, d_da, d_dm
