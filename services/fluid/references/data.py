"""Reference values for judging the fluid models, loaded from tests/data/ and interpolated.

Every function takes numpy arrays (or floats) and returns numpy arrays of the same shape,
dimensionless with the still-water depth h (d) and g. Outside the range where a reference is
defined it raises ValueError naming the argument and the range; nothing is extrapolated.

Wall reflection and solitary wave (fully nonlinear potential flow, computed in this
repository by services/fluid/references/conformal.py, tables built by
`python -m services.fluid.references.tables wall|solitary`):
- wall_runup(a/h): maximum run-up R/h of a solitary wave at a vertical wall, flat bed;
- wall_peak_force(a/h): peak excess wall force (F - rho g h^2/2) / (rho g h^2);
- solitary_celerity(a/h): Froude number c / sqrt(g h) of the exact solitary wave;
- solitary_integrals(a/h): its mass, impulse and energies;
each with an `*_uncertainty` companion: the numerical error estimated from two resolutions.
Cubic-spline interpolation between the nodes adds less than the leave-one-out error measured
in tests/test_references.py (a bound, with the node spacing doubled): 1.5e-4 of the run-up,
1.1e-3 of the force, 8e-5 of the Froude number.

Plane beach (laboratory): beach_runup(H/d, slope, breaking) from the measurements of
Synolakis (1987, J. Fluid Mech. 185, 523-545) on a 1:19.85 beach, and the non-breaking run-up
law R/d = 2.831 sqrt(cot beta) (H/d)^(5/4) of the same paper for other slopes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

DATA = Path(__file__).resolve().parents[3] / "tests" / "data"
WALL_TABLE = DATA / "wall_reflection_fnpf.csv"
SOLITARY_TABLE = DATA / "solitary_wave_fnpf.csv"


@dataclass(frozen=True)
class Table:
    """A committed reference table: column name -> values, sorted by its first column."""

    path: Path
    columns: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]


@cache
def load_table(path: Path) -> Table:
    """Read a CSV table: '#' comment lines, then a header row of names, then numbers."""
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and ln[0] != "#"]
    names = lines[0].split(",")
    arr = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]], dtype=float)
    if arr.ndim != 2 or arr.shape[1] != len(names):
        raise ValueError(f"{path}: expected {len(names)} columns in every row")
    cols = {n: arr[:, i] for i, n in enumerate(names)}
    order = np.argsort(cols[names[0]])
    return Table(path, {n: v[order] for n, v in cols.items()})


def _check_range(name: str, x: np.ndarray, lo: float, hi: float, what: str) -> None:
    bad = ~((x >= lo - 1e-12) & (x <= hi + 1e-12))
    if np.any(bad):
        v = x[bad].flat[0]
        raise ValueError(f"{name} = {v:g} is outside [{lo:g}, {hi:g}], the range where {what} "
                         "is tabulated")


@cache
def _spline(path: Path, column: str) -> CubicSpline:
    t = load_table(path)
    return CubicSpline(t.columns[next(iter(t.columns))], t[column])


def _interp(path: Path, column: str, name: str, x, what: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    t = load_table(path)
    key = t.columns[next(iter(t.columns))]
    _check_range(name, x, float(key[0]), float(key[-1]), what)
    return np.asarray(_spline(path, column)(x), dtype=float)


def _interp_err(path: Path, column: str, name: str, x, what: str) -> np.ndarray:
    """Numerical error of a tabulated column, linearly interpolated (it is a bound)."""
    x = np.asarray(x, dtype=float)
    t = load_table(path)
    key = t.columns[next(iter(t.columns))]
    _check_range(name, x, float(key[0]), float(key[-1]), what)
    return np.interp(x, key, t[column + "_err"])


# -- vertical wall -------------------------------------------------------------------------

_WALL = "the fully nonlinear wall reflection"


def wall_runup(a_over_h) -> np.ndarray:
    """Maximum run-up R/h at a vertical wall of a solitary wave of height a/h (flat bed)."""
    return _interp(WALL_TABLE, "runup", "a_over_h", a_over_h, _WALL)


def wall_runup_uncertainty(a_over_h) -> np.ndarray:
    """Estimated numerical error of wall_runup (absolute, in R/h)."""
    return _interp_err(WALL_TABLE, "runup", "a_over_h", a_over_h, _WALL)


def wall_peak_force(a_over_h) -> np.ndarray:
    """Peak excess horizontal force on the wall, (F - rho g h^2 / 2) / (rho g h^2)."""
    return _interp(WALL_TABLE, "force", "a_over_h", a_over_h, _WALL)


def wall_peak_force_uncertainty(a_over_h) -> np.ndarray:
    """Estimated numerical error of wall_peak_force (absolute, in rho g h^2)."""
    return _interp_err(WALL_TABLE, "force", "a_over_h", a_over_h, _WALL)


def su_mirie_runup(a_over_h) -> np.ndarray:
    """Third-order run-up R/h = 2e + e^2/2 + 3e^3/4 (Su & Mirie 1980, JFM 98, 509-525): lower
    order than wall_runup, for comparison only."""
    e = np.asarray(a_over_h, dtype=float)
    return 2.0 * e + 0.5 * e**2 + 0.75 * e**3


# -- solitary wave -------------------------------------------------------------------------

_SOL = "the exact solitary wave"


def solitary_celerity(a_over_h) -> np.ndarray:
    """Froude number c / sqrt(g h) of the exact solitary wave of height a/h."""
    return _interp(SOLITARY_TABLE, "froude", "a_over_h", a_over_h, _SOL)


def solitary_celerity_uncertainty(a_over_h) -> np.ndarray:
    return _interp_err(SOLITARY_TABLE, "froude", "a_over_h", a_over_h, _SOL)


def solitary_integrals(a_over_h) -> dict[str, np.ndarray]:
    """Mass M/h^2, impulse I/(h^2 sqrt(g h)), kinetic and potential energy E/(rho g h^3)."""
    return {c: _interp(SOLITARY_TABLE, c, "a_over_h", a_over_h, _SOL)
            for c in ("mass", "impulse", "kinetic", "potential")}


def fenton_celerity_squared(a_over_h) -> np.ndarray:
    """c^2/(g h) of Fenton's (1972, JFM 53, 257-271) ninth-order solitary wave: a published
    series, accurate for small a/h, used to check the computed table."""
    e = np.asarray(a_over_h, dtype=float)
    coef = (1.0, 1.0, -0.05, -3.0 / 70.0, -0.0342857, -0.0315195, -0.0292784, -0.0268451,
            -0.0302634, -0.0219347)
    return np.polynomial.polynomial.polyval(e, coef)


# -- plane beach (laboratory) --------------------------------------------------------------

SYNOLAKIS_COT = 19.85
# Breaking starts on the run-up at H/d = 0.044 on 1:19.85 (Synolakis 1987).
SYNOLAKIS_BREAKING_HD = 0.044
SYNOLAKIS_RANGE = (0.005, 0.633)  # the range of his measured H/d on 1:19.85
# R/d = A (H/d)^B, least squares in log-log to the laboratory points of Synolakis (1987) on
# 1:19.85 (77 points, as tabulated in the NTHMP benchmark suite, problem 4): non-breaking
# 29 points with H/d <= 0.044, relative scatter 7.3 % rms (17 % max); breaking 48 points,
# 2.9 % rms (5.8 % max). The breaking fit is within 2 % of Synolakis's own fit
# R/d = 1.109 (H/d)^0.582 over 0.045 <= H/d <= 0.63.
LAB_FIT_NONBREAKING = (4.1092, 1.0118, 0.073)
LAB_FIT_BREAKING = (1.0798, 0.5695, 0.029)


def synolakis_runup_law(h_over_d, slope) -> np.ndarray:
    """Non-breaking run-up law R/d = 2.831 sqrt(cot beta) (H/d)^(5/4) (Synolakis 1987, Eq.
    shallow-water theory), `slope` = cot beta (the S of a 1:S beach)."""
    hd = np.asarray(h_over_d, dtype=float)
    return 2.831 * math.sqrt(float(slope)) * hd**1.25


def synolakis_nonbreaking_limit(slope) -> float:
    """Largest H/d that does not break on a 1:S beach: the laboratory onset 0.044 on 1:19.85,
    else Synolakis's (1987) criterion H/d < 0.818 (cot beta)^(-10/9)."""
    if abs(float(slope) - SYNOLAKIS_COT) < 1e-6:
        return SYNOLAKIS_BREAKING_HD
    return 0.818 * float(slope) ** (-10.0 / 9.0)


def beach_runup(h_over_d, slope, breaking: bool) -> np.ndarray:
    """Maximum run-up R/d of a solitary wave H/d on a plane 1:S beach (`slope` = S = cot beta).

    On 1:19.85 both regimes come from the laboratory fit (see LAB_FIT_*; `breaking` picks the
    regime, and H/d must lie in it). On other slopes only non-breaking waves have a reference,
    the run-up law (lower order: shallow-water theory); a breaking wave there raises."""
    hd = np.asarray(h_over_d, dtype=float)
    s = float(slope)
    lab = abs(s - SYNOLAKIS_COT) < 1e-6
    if breaking:
        if not lab:
            raise ValueError(f"slope = 1:{s:g}: breaking run-up has laboratory data only on "
                             f"1:{SYNOLAKIS_COT:g} (Synolakis 1987)")
        _check_range("H_over_d", hd, SYNOLAKIS_BREAKING_HD, SYNOLAKIS_RANGE[1],
                     "breaking run-up on 1:19.85")
        a, b, _ = LAB_FIT_BREAKING
        return a * hd**b
    _check_range("H_over_d", hd, SYNOLAKIS_RANGE[0], synolakis_nonbreaking_limit(s),
                 f"non-breaking run-up on 1:{s:g}")
    if lab:
        a, b, _ = LAB_FIT_NONBREAKING
        return a * hd**b
    return synolakis_runup_law(hd, s)


def beach_runup_uncertainty(h_over_d, slope, breaking: bool) -> np.ndarray:
    """Relative scatter (rms) of the laboratory points about beach_runup on 1:19.85."""
    r = beach_runup(h_over_d, slope, breaking)
    frac = LAB_FIT_BREAKING[2] if breaking else LAB_FIT_NONBREAKING[2]
    return frac * r
