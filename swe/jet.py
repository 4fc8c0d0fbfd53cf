"""The granular-jet scenario: a jet falling along gravity from a funnel onto the inclined plate.

Jet parameters: volume flux ``q`` (given, or the funnel law of thesis 5.9, ``Q = 0.29 pi rho
sqrt(g) D^(5/2)`` read as a grain-volume flux and divided by the layer's solid fraction
``phi``), impact speed ``w`` (given, or free fall from the nozzle ``sqrt(2 g H_f)``, thesis
5.1.1), jet radius ``R`` (given, or from continuity ``sqrt(q / (pi w))``). Matched to a DPM run
by :func:`from_dpm`.

How the jet enters the depth-averaged model (``impact=``):

* ``"inviscid"`` (default), after Johnson & Gray (2011): the impact region is an inviscid flow
  whose outflow enters the depth-averaged model. Bernoulli with gravity negligible over the
  impact region gives the sheet the jet's full speed ``w`` in every direction; its thickness at
  distance r from the impact point is the far field of an inviscid round jet hitting a plane
  at ``beta = 90 deg - zeta`` to it (Hasson & Peck 1964 for two colliding jets, whose symmetry
  plane is the plate), ``h r = R^2 F(theta)``, ``F = sin^3 beta / (2 (1 - cos beta cos
  theta)^2)``, theta measured from down-slope. It carries exactly the jet's volume flux
  (``int F = pi``), tangential momentum flux ``q w sin(zeta)`` down-slope (``int F cos = pi cos
  beta``) and kinetic energy flux ``q w^2 / 2``. The material is supplied in the annulus
  ``r_imp / 2 <= r <= r_imp`` around the impact point (``r_imp``: the jet radius, at least two
  cells) with velocity ``w`` radially outward, the volume per unit azimuth ``q F / pi`` spread
  uniformly in r, so past ``r_imp`` the pressure-free sheet is exactly the inviscid one;
* ``"dissipative"``: the inviscid sheet's thickness distribution and directions, supplied at
  the speed ``lambda w`` with ``lambda = 1 - mu_i cos(zeta)`` (:func:`sheet_speed_ratio`). The
  plate takes the jet's normal momentum flux ``rho q w cos(zeta)`` as a normal force under the
  footprint, far above the layer's weight there; Coulomb friction ``mu_i`` on that force
  removes ``mu_i rho q w cos(zeta) sin(zeta)`` of the tangential momentum flux
  ``rho q w sin(zeta)`` that the inviscid impact hands on unchanged, so the sheet leaves at
  ``lambda w`` and, by continuity, ``1 / lambda`` times thicker. ``mu_i`` is the grains'
  sliding friction under the jet (default 0.5; :func:`from_dpm` takes the DPM species'
  contact friction); ``mu_i = 0`` is the inviscid impact exactly (docs/swe.md);
* ``"mass_source"``: the jet as a mass source over its elliptical footprint (semi-axes
  ``R / cos zeta`` down-slope and ``R`` across) keeping only the tangential momentum
  ``w sin(zeta)``: the plate-normal part (~80 % of the energy at 26.7 deg) is lost.

Boundaries are :class:`swe.Outflow` on all sides (material that leaves the plate is gone, as
particles leaving the DPM domain are deleted, and none comes in from beyond the plate's edge),
the plate starts dry.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from granjet.errors import ConfigError

from ._validate import check_range
from .friction import FrictionLaw, PouliquenForterre, from_closure
from .grid import Boundaries, Grid
from .model import Model, SavageHutter
from .solver import Solution, Source, solve

#: The illustrative Pouliquen-Forterre parameter set, chosen so that both of Johnson & Gray's
#: regimes appear between 23 and 28 deg (a blunted region at 23 deg, a teardrop at 28 deg); not
#: their calibration for sand, which the thesis does not give.
ILLUSTRATIVE_FRICTION = PouliquenForterre(delta1_deg=22.0, delta2_deg=40.0, delta3_deg=24.0,
                                          beta=0.136, L=0.3e-3)
#: The law calibrated from our own DPM chute flows with the thesis's species
#: (``granjet closure --preset full``; docs/closure.md), shipped as package data: a copy of
#: reference/closure/closure.json (tests/swe/test_from_closure.py keeps the two equal).
CLOSURE_PATH = resources.files("swe") / "data" / "closure.json"
#: The glass-bead Pouliquen-Forterre law of Gray's group (docs/jg2011.md): the dynamic branch
#: as Gray & Edwards (2014, J. Fluid Mech. 755) give it for Forterre & Pouliquen's (2003)
#: glass beads, tan d1 = 0.381863, tan d2 = 0.643468, beta = 0.136, L = 0.825 mm; the static
#: branch d3 = d1 + 1.2 deg, the offset of Pouliquen & Forterre's (2002) glass beads
#: (d1 = 21.0, d3 = 22.2 deg), kappa = 1e-3 as there.
JG2011_FRICTION = PouliquenForterre(delta1_deg=math.degrees(math.atan(0.381863)),
                                    delta2_deg=math.degrees(math.atan(0.643468)),
                                    delta3_deg=math.degrees(math.atan(0.381863)) + 1.2,
                                    beta=0.136, L=0.825e-3, kappa=1e-3)
#: The calibrated law refitted together with the basal friction of a DPM jet's thin sheet
#: (``granjet thin-friction``; docs/swe.md), shipped as package data: a copy of
#: reference/thin-friction/thin_friction.json (tests/swe/test_from_closure.py keeps the two
#: equal). It departs from the calibrated law only below ~3 particle diameters.
THIN_PATH = resources.files("swe") / "data" / "thin_friction.json"
#: The laws calibrated on our own particles, by name: laws of h / d, made for a run's particle
#: diameter by :func:`calibrated_friction`.
CALIBRATED = {"closure": CLOSURE_PATH, "thin": THIN_PATH}
#: Friction laws by name (the calibrated ones at the calibration's d = 0.6 mm).
FRICTION_LAWS = {"illustrative": ILLUSTRATIVE_FRICTION, "jg2011": JG2011_FRICTION,
                 **{k: from_closure(v) for k, v in CALIBRATED.items()}}
#: Friction used by default: the calibrated law.
DEFAULT_FRICTION = FRICTION_LAWS["closure"]


def calibrated_friction(name: str = "closure", particle_diameter_m: float | None = None):
    """A law calibrated on our particles (:data:`CALIBRATED`: ``"closure"``, ``"thin"``) for
    particles of diameter ``particle_diameter_m`` [m] (None: the calibration's own 0.6 mm):
    its length L = A d scales with d, as the law is one of h / d and Fr."""
    if name not in CALIBRATED:
        raise ConfigError(f"friction = {name!r} is not allowed: must be one of "
                          f"{sorted(CALIBRATED)}")
    return from_closure(CALIBRATED[name], particle_diameter_m)


def funnel_volume_flux(nozzle_diameter_m: float, solid_fraction: float = 0.6,
                       g: float = 9.81) -> float:
    """Bulk volume flux [m^3/s] of the funnel law (thesis 5.9) for nozzle diameter D [m]."""
    check_range("nozzle_diameter_m", nozzle_diameter_m, 0.0, None, lo_open=True, units="m")
    check_range("solid_fraction", solid_fraction, 0.0, 1.0, lo_open=True)
    return 0.29 * math.pi * math.sqrt(g) * nozzle_diameter_m ** 2.5 / solid_fraction


IMPACT_MODELS = ("inviscid", "dissipative", "mass_source")


def sheet_speed_ratio(inclination_deg: float, impact_friction: float) -> float:
    """``lambda = 1 - mu_i cos(zeta)``: the dissipative impact's sheet speed over the jet's
    (module docstring) [1], for zeta [deg] and the friction mu_i under the jet [1], in
    [0, 1 / cos(zeta)); 1 (the inviscid impact) at mu_i = 0."""
    check_range("inclination_deg", inclination_deg, 0.0, 90.0, lo_open=True, hi_open=True,
                units="deg")
    cz = math.cos(math.radians(inclination_deg))
    check_range("impact_friction", impact_friction, 0.0, 1.0 / cz, hi_open=True)
    return 1.0 - impact_friction * cz


@dataclass(frozen=True)
class JetScenario:
    """A ready-to-run jet case (see :func:`jet`).

    model, grid, source, boundaries: as :func:`swe.solve` takes them.
    volume_flux [m^3/s], impact_speed [m/s], jet_radius [m]: the jet's parameters.
    impact_x, impact_y: where the jet's axis meets the plate [m].
    impact: the impact model (``"inviscid"``, ``"dissipative"`` or ``"mass_source"``);
        impact_radius: outer radius of the sheet's supply annulus [m] (NaN for the mass
        source).
    attrs: what the Fields Dataset records about the jet.
    """

    model: Model
    grid: Grid
    source: Source
    boundaries: Boundaries
    volume_flux: float
    impact_speed: float
    jet_radius: float
    impact_x: float
    impact_y: float
    attrs: dict
    impact: str = "inviscid"
    impact_radius: float = math.nan

    def solve(self, t_end: float, **kw) -> Solution:
        """Run from a dry plate to ``t_end`` [s]; keywords go to :func:`swe.solve`."""
        z = np.zeros(self.grid.shape)
        attrs = {**self.attrs, **kw.pop("attrs", {})}
        return solve(self.model, self.grid, z, z, z, t_end, boundaries=self.boundaries,
                     source=self.source, attrs=attrs, **kw)


def sheet_thickness_factor(theta, inclination_deg: float):
    """``F(theta) = h r / R^2`` of the inviscid sheet (module docstring) [1]; theta [rad]
    from down-slope, counter-clockwise towards +y."""
    b = math.radians(90.0 - inclination_deg)
    return math.sin(b) ** 3 / (2.0 * (1.0 - math.cos(b) * np.cos(theta)) ** 2)


def inviscid_impact_source(grid: Grid, impact_x: float, impact_y: float, volume_flux: float,
                           speed: float, inclination_deg: float, radius: float) -> Source:
    """The inviscid impact model's source (module docstring): volume flux [m^3/s] supplied at
    ``speed`` [m/s] radially outward from (impact_x, impact_y) [m], in the annulus
    ``radius / 2 <= r <= radius`` [m], azimuthal weight F(theta).

    Integrated by a polar quadrature (uniform in r and theta, at least 8 points per cell
    width each way) binned into cells: the total volume flux is exact, the momentum and
    energy fluxes are the quadrature's (spectrally accurate in theta); each cell's velocity is
    the mean of its points', so a cell spanning directions dtheta ~ dx / r keeps a fraction
    ~ 1 - dtheta^2 / 12 of their energy.
    """
    check_range("radius", radius, 2.0 * max(grid.dx, grid.dy), None, units="m")
    for name, c, lo, hi in (("impact_x", impact_x, grid.x0, grid.x1),
                            ("impact_y", impact_y, grid.y0, grid.y1)):
        check_range(f"{name} (with the impact radius {radius:g} m)", c, lo + radius, hi - radius,
                    units="m")
    dmin = min(grid.dx, grid.dy)
    n_r = max(16, int(math.ceil(8 * 0.5 * radius / dmin)))
    n_t = max(256, int(math.ceil(8 * 2 * math.pi * radius / dmin)))
    r = radius * (0.5 + 0.5 * (np.arange(n_r) + 0.5) / n_r)
    th = 2 * math.pi * (np.arange(n_t) + 0.5) / n_t
    R, T = np.meshgrid(r, th)
    wgt = np.broadcast_to(sheet_thickness_factor(th, inclination_deg)[:, None], R.shape)
    wgt = volume_flux * wgt / wgt.sum()  # volume flux of each point [m^3/s]
    X, Y = impact_x + R * np.cos(T), impact_y + R * np.sin(T)
    i = np.clip(((X - grid.x0) / grid.dx).astype(int), 0, grid.nx - 1)
    j = np.clip(((Y - grid.y0) / grid.dy).astype(int), 0, grid.ny - 1)
    acc = np.zeros((3,) + grid.shape)
    for c, f in enumerate((wgt, wgt * speed * np.cos(T), wgt * speed * np.sin(T))):
        np.add.at(acc[c], (j.ravel(), i.ravel()), f.ravel())
    rate = acc[0] / (grid.dx * grid.dy)
    fed = acc[0] > 0
    u = np.where(fed, acc[1] / np.where(fed, acc[0], 1.0), 0.0)
    v = np.where(fed, acc[2] / np.where(fed, acc[0], 1.0), 0.0)
    return Source(rate, u, v)


def jet(inclination_deg: float = 26.7, fall_height_m: float = 0.05,
        nozzle_diameter_m: float = 0.015, *, x_range=(-0.021, 0.25), y_range=(0.0, 0.15),
        cell_size_m: float = 1e-3, impact_x: float = 0.03, impact_y: float | None = None,
        volume_flux: float | None = None, solid_fraction: float = 0.6,
        impact_speed: float | None = None, jet_radius: float | None = None,
        impact: str = "inviscid", impact_radius: float | None = None,
        impact_friction: float = 0.5,
        friction: FrictionLaw = DEFAULT_FRICTION,
        earth_pressure: float | SavageHutter = 1.0, g: float = 9.81) -> JetScenario:
    """Build the jet case with the DPM jet's physical parameters.

    inclination_deg: plate angle zeta [deg], in (0, 90).
    fall_height_m: fall height H_f from nozzle to plate [m], > 0.
    nozzle_diameter_m: funnel outlet diameter D [m], > 0.
    x_range, y_range: plate extent [m] (defaults: the thesis's table 3.1).
    cell_size_m: grid spacing [m], > 0 (rounded so cells tile the plate).
    impact_x, impact_y: where the jet's axis meets the plate [m] (defaults: x = 0.03 m, the
        impingement centre of thesis 5.1.2, and the middle of the plate across).
    volume_flux: bulk volume flux [m^3/s], > 0; default from the funnel law with
        ``solid_fraction`` (in (0, 1]).
    impact_speed: jet speed at the plate [m/s], > 0; default ``sqrt(2 g H_f)``.
    jet_radius: jet radius at the plate [m], > 0; default ``sqrt(q / (pi w))``.
    impact: ``"inviscid"`` (Johnson & Gray's coupling, default), ``"dissipative"`` or
        ``"mass_source"`` (module docstring).
    impact_friction: mu_i of the ``"dissipative"`` impact [1], in [0, 1 / cos(zeta)).
    impact_radius: outer radius of the inviscid supply annulus [m]; default the jet radius,
        at least two cells.
    friction, earth_pressure, g: as in :class:`swe.Model`.
    """
    check_range("inclination_deg", inclination_deg, 0.0, 90.0, lo_open=True, hi_open=True,
                units="deg")
    check_range("fall_height_m", fall_height_m, 0.0, None, lo_open=True, units="m")
    check_range("nozzle_diameter_m", nozzle_diameter_m, 0.0, None, lo_open=True, units="m")
    if impact not in IMPACT_MODELS:
        raise ConfigError(f"impact = {impact!r} is not allowed: one of {IMPACT_MODELS}")
    (x0, x1), (y0, y1) = map(float, x_range), map(float, y_range)
    check_range("x_range[1]", x1, x0, None, lo_open=True, units="m")
    check_range("y_range[1]", y1, y0, None, lo_open=True, units="m")
    check_range("cell_size_m", cell_size_m, 0.0, min(x1 - x0, y1 - y0), lo_open=True, units="m")
    impact_y = 0.5 * (y0 + y1) if impact_y is None else impact_y
    check_range("impact_x", impact_x, x0, x1, units="m")
    check_range("impact_y", impact_y, y0, y1, units="m")
    q = (funnel_volume_flux(nozzle_diameter_m, solid_fraction, g) if volume_flux is None
         else check_range("volume_flux", volume_flux, 0.0, None, lo_open=True, units="m^3/s"))
    w = (math.sqrt(2.0 * g * fall_height_m) if impact_speed is None
         else check_range("impact_speed", impact_speed, 0.0, None, lo_open=True, units="m/s"))
    radius = (math.sqrt(q / (math.pi * w)) if jet_radius is None
              else check_range("jet_radius", jet_radius, 0.0, None, lo_open=True, units="m"))
    model = Model(inclination_deg, friction, earth_pressure, g)
    grid = Grid(max(1, round((x1 - x0) / cell_size_m)), max(1, round((y1 - y0) / cell_size_m)),
                x0, x1, y0, y1)
    attrs = {"fall_height_m": float(fall_height_m), "nozzle_diameter_m": float(nozzle_diameter_m),
             "volume_flux_m3_s": q, "impact_speed_m_s": w, "jet_radius_m": radius,
             "impingement_x_m": float(impact_x), "impingement_y_m": float(impact_y),
             "impact_model": impact}
    if impact in ("inviscid", "dissipative"):
        lam = 1.0 if impact == "inviscid" else sheet_speed_ratio(inclination_deg,
                                                                  impact_friction)
        r_imp = max(radius, 2.0 * max(grid.dx, grid.dy)) if impact_radius is None else \
            check_range("impact_radius", impact_radius, 0.0, None, lo_open=True, units="m")
        source = inviscid_impact_source(grid, impact_x, impact_y, q, lam * w, inclination_deg,
                                        r_imp)
        attrs.update(impact_radius_m=r_imp, sheet_speed_ratio=lam,
                     source_profile="inviscid sheet (Hasson-Peck far field) supplied radially "
                     f"at speed {lam:.4g} w in r_imp/2 <= r <= r_imp")
        if impact == "dissipative":
            attrs["impact_friction"] = float(impact_friction)
    else:
        r_imp = math.nan
        cz = math.cos(math.radians(inclination_deg))
        rate = _ellipse_rate(grid, impact_x, impact_y, radius / cz, radius, q)
        source = Source(rate, u=w * math.sin(math.radians(inclination_deg)), v=0.0)
        attrs["source_profile"] = "top-hat ellipse, semi-axes R/cos(zeta) x R, u = w sin(zeta)"
    return JetScenario(model, grid, source, Boundaries.open_plate(), q, w, radius, float(impact_x),
                       float(impact_y), attrs, impact, r_imp)


#: The plate of the Johnson & Gray cases (docs/jg2011.md): the thesis's plate lengthened
#: down-slope to 0.5 m and widened to 0.2 m, so that a teardrop of J&G's 0.26 m and the
#: supercritical flow around it fit on it.
JG2011_PLATE = {"x_range": (-0.021, 0.5), "y_range": (0.0, 0.2)}


def jg2011(inclination_deg: float = 26.7, fall_height_m: float = 0.05, **jet_kw) -> JetScenario:
    """Johnson & Gray's (2011) jet as docs/jg2011.md sets it up: :func:`jet` with the
    glass-bead law ``JG2011_FRICTION``, the plate ``JG2011_PLATE``, the nozzle D = 15 mm, the
    funnel-law flux, free fall from H_f and the inviscid impact (the defaults of :func:`jet`
    for the rest). Keywords go to :func:`jet` and override any of these."""
    kw = {"nozzle_diameter_m": 0.015, "friction": JG2011_FRICTION, "cell_size_m": 2e-3,
          **JG2011_PLATE, **jet_kw}
    return jet(inclination_deg, fall_height_m, **kw)


def _ellipse_rate(grid: Grid, xc, yc, ax, ay, q, sub=8):
    """Uniform source over the ellipse, cell-area weighted by ``sub x sub`` subsampling."""
    off = (np.arange(sub) + 0.5) / sub - 0.5
    X, Y = grid.meshgrid()
    frac = np.zeros(grid.shape)
    for ox in off:
        for oy in off:
            frac += (((X + ox * grid.dx - xc) / ax) ** 2 + ((Y + oy * grid.dy - yc) / ay) ** 2) <= 1
    if frac.sum() == 0:  # ellipse smaller than a sub-cell: put it in the nearest cell
        frac[np.argmin(np.abs(grid.y - yc)), np.argmin(np.abs(grid.x - xc))] = 1.0
    return frac * (q / (frac.sum() * grid.dx * grid.dy))


@dataclass(frozen=True)
class DpmJetInputs:
    """The jet of a DPM run directory or reference folder, as :func:`read_dpm_inputs` reads it.

    inclination_deg [deg], fall_height_m [m], nozzle_diameter_m [m], gravity [m/s^2];
    impact_x, impact_y: where the funnel axis meets the plate [m];
    x_range, y_range: the plate [m];
    particle_diameter [m], particle_density [kg/m^3];
    particle_flux: particles per second through the funnel outlet over the steady part [1/s];
    flux_drift: relative change of that rate between the steady part's two halves [1];
    phi: the layer's typical volume fraction [1];
    volume_flux: bulk volume flux ``particle_flux * pi d^3 / 6 / phi`` [m^3/s];
    impact_speed: mean speed of the falling column 5-20 mm above the plate [m/s];
    jet_radius: the column's radius there [m];
    steady_from: start of the steady part [s]; source: what phi and the flux came from.
    """

    inclination_deg: float
    fall_height_m: float
    nozzle_diameter_m: float
    gravity: float
    impact_x: float
    impact_y: float
    x_range: tuple
    y_range: tuple
    particle_diameter: float
    particle_density: float
    particle_flux: float
    flux_drift: float
    phi: float
    volume_flux: float
    impact_speed: float
    jet_radius: float
    steady_from: float
    source: str

    def jet_kwargs(self) -> dict:
        """Keywords of :func:`jet` for this jet."""
        return dict(inclination_deg=self.inclination_deg, fall_height_m=self.fall_height_m,
                    nozzle_diameter_m=self.nozzle_diameter_m, x_range=self.x_range,
                    y_range=self.y_range, impact_x=self.impact_x, impact_y=self.impact_y,
                    volume_flux=self.volume_flux, impact_speed=self.impact_speed,
                    jet_radius=self.jet_radius, g=self.gravity)


def _read_json(path: Path, required: bool):
    if not path.is_file():
        if required:
            raise ConfigError(f"{path} is missing: a DPM run directory or reference folder "
                              "holds config.toml, inputs.json and diagnostics.csv")
        return None
    return json.loads(path.read_text())


def _steady_window(diag: dict, path: Path):
    """Rows of the steady part: the second half of the record in time (the funnel's outflow
    settles within the first ~0.1 s of a thesis-steady run; the jet's column and the layer
    under it within the first half of any run long enough to compare)."""
    t = diag["time"]
    if t.size < 4 or not np.all(np.diff(t) > 0):
        raise ConfigError(f"{path}: time must be increasing over at least 4 rows, got {t.size}")
    return t >= 0.5 * (t[0] + t[-1])


def _column_mean(diag, key, rows, path, units):
    if key not in diag:
        raise ConfigError(f"{path}: column {key!r} [{units}] is missing")
    vals = diag[key][rows]
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        raise ConfigError(f"{path}: column {key!r} [{units}] has no finite value in the steady "
                          "part (no falling column detected)")
    return float(vals.mean())


def read_dpm_inputs(path, *, phi: float | None = None) -> DpmJetInputs:
    """The jet of a DPM run directory or ``reference/NAME/`` folder, parsed from its files
    (``inputs.json``, ``config.toml``, ``diagnostics.csv``, optional ``metrics.json``; see
    docs/swe.md). The rule:

    * steady part: the rows in the second half of the record's time span;
    * particle flux: ``outlet_passed`` (cumulative) over the steady part, first to last row;
    * impact speed, jet radius: means of ``column_speed_m_s``, ``column_radius_m`` over the
      steady part (NaN rows skipped), as measured 5-20 mm above the plate, no free-fall
      extrapolation;
    * phi: the argument if given, else ``metrics.json``'s ``phi``, else an error.
    """
    path = Path(path)
    if not path.is_dir():
        raise ConfigError(f"path = {str(path)!r} is not a directory")
    inp = _read_json(path / "inputs.json", True)
    metrics = _read_json(path / "metrics.json", False) or {}
    cfg_file = path / "config.toml"
    if not cfg_file.is_file():
        raise ConfigError(f"{cfg_file} is missing")
    cfg = tomllib.loads(cfg_file.read_text())
    for key, sec, name in (("inclination_deg", "domain", "inclination_deg"),
                           ("fall_height_m", "funnel", "fall_height"),
                           ("nozzle_diameter_m", "funnel", "outlet_diameter")):
        c = cfg.get(sec, {}).get(name)
        if c is not None and not math.isclose(float(c), float(inp[key]), rel_tol=1e-9):
            raise ConfigError(f"{path}: inputs.json {key} = {inp[key]!r} disagrees with "
                              f"config.toml [{sec}] {name} = {c!r}")
    diag = _read_diagnostics(path / "diagnostics.csv")
    rows = _steady_window(diag, path)
    t, n = diag["time"][rows], diag["outlet_passed"][rows]
    rate = float((n[-1] - n[0]) / (t[-1] - t[0]))
    mid = t.size // 2
    r1 = (n[mid] - n[0]) / (t[mid] - t[0])
    r2 = (n[-1] - n[mid]) / (t[-1] - t[mid])
    src = "phi argument"
    if phi is None:
        if "phi" not in metrics:
            raise ConfigError(f"phi is missing: {path} has no metrics.json with 'phi'; pass "
                              "phi = the layer's typical volume fraction, in (0, 1]")
        phi, src = metrics["phi"], "metrics.json phi"
    phi = check_range("phi", phi, 0.0, 1.0, lo_open=True)
    d = float(inp["particle_diameter_m"])
    check_range("outlet particle flux", rate, 0.0, None, lo_open=True, units="1/s")
    return DpmJetInputs(
        inclination_deg=float(inp["inclination_deg"]), fall_height_m=float(inp["fall_height_m"]),
        nozzle_diameter_m=float(inp["nozzle_diameter_m"]), gravity=float(inp["gravity_m_s2"]),
        impact_x=float(inp["impact_x_m"]), impact_y=float(inp["impact_y_m"]),
        x_range=tuple(map(float, inp["plate_x_m"])), y_range=tuple(map(float, inp["plate_y_m"])),
        particle_diameter=d, particle_density=float(inp["particle_density_kg_m3"]),
        particle_flux=rate, flux_drift=float(abs(r2 - r1) / rate), phi=phi,
        volume_flux=rate * math.pi * d ** 3 / 6.0 / phi,
        impact_speed=_column_mean(diag, "column_speed_m_s", rows, path, "m/s"),
        jet_radius=_column_mean(diag, "column_radius_m", rows, path, "m"),
        steady_from=float(t[0]), source=f"{path.name}: outlet_passed over t >= {t[0]:.4g} s, "
        f"{src}")


def _read_diagnostics(path: Path) -> dict:
    if not path.is_file():
        raise ConfigError(f"{path} is missing")
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ConfigError(f"{path} has no rows")
    out = {}
    for key in rows[0]:
        out[key] = np.array([float(r[key]) if r[key] not in ("", None) else math.nan
                             for r in rows])
    for key in ("time", "outlet_passed"):
        if key not in out:
            raise ConfigError(f"{path}: column {key!r} is missing")
    return out


def from_dpm(path, *, phi: float | None = None, **jet_kw) -> JetScenario:
    """The jet of a DPM run (a run directory or a ``reference/NAME/`` folder) as a shallow-flow
    case: the same plate, inclination, fall height, nozzle, impact point, measured flux, impact
    speed and jet radius (:func:`read_dpm_inputs`). Keywords go to :func:`jet` (cell size,
    friction, impact model, ...) and may override any matched input; the ``"dissipative"``
    impact's ``impact_friction`` defaults to the run's species contact friction
    (config.toml ``[species] friction``). ``friction`` defaults to the calibrated law made of
    the run's own particles (:func:`calibrated_friction` at its particle diameter); a name of
    :data:`CALIBRATED` (``"closure"``, ``"thin"``) gives that law at the run's diameter, and a
    law object is used as it is."""
    m = read_dpm_inputs(path, phi=phi)
    fr = jet_kw.get("friction", "closure")
    if isinstance(fr, str):
        jet_kw = {**jet_kw, "friction": calibrated_friction(fr, m.particle_diameter)}
    if jet_kw.get("impact") == "dissipative" and "impact_friction" not in jet_kw:
        cfg = tomllib.loads((Path(path) / "config.toml").read_text())
        mu_c = cfg.get("species", {}).get("friction")
        if mu_c is None:
            raise ConfigError(f"{path}/config.toml has no [species] friction for the "
                              "dissipative impact; pass impact_friction")
        jet_kw = {**jet_kw, "impact_friction": float(mu_c)}
    sc = jet(**{**m.jet_kwargs(), **jet_kw})
    attrs = {**sc.attrs, "matched_inputs": m.source, "phi": m.phi,
             "particle_flux_per_s": m.particle_flux, "particle_flux_drift": m.flux_drift,
             "particle_diameter_m": m.particle_diameter}
    return dataclasses.replace(sc, attrs=attrs)
