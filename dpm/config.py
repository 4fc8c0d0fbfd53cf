"""Granular-jet scenario configuration: TOML -> frozen dataclasses, validated before any work.

A configuration is a TOML file with the tables ``[species]``, ``[domain]``, ``[funnel]``,
``[base]``, ``[run]``, ``[output]`` and ``[checkpoint]``; every key is optional and falls back
to the defaults below (which are the thesis steady case, tables 3.1/3.2 with d = 0.6 mm).
Every key, its units and its allowed range are documented in ``docs/config.md``.

``load_config(path, preset=..., overrides=[...])`` is the single entry point: it merges a preset,
a file and ``key=value`` overrides (in that order), rejects unknown keys and wrong types, checks
ranges and physical consistency, and raises one :class:`ConfigError` listing every problem.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_type_hints

from granjet.errors import ConfigError, range_message

from .species import _Spheres  # radius, mass, pair_mass from diameter and density

PRESET_DIR = Path(__file__).resolve().parent / "presets"

# Rough random sequential addition of equal discs jams at an areal coverage of 0.547
# (Feder 1980); above that the base cannot be built by random placement.
RSA_JAMMING_COVERAGE = 0.547

# [funnel] insertion modes (dpm.jet.JetScenario.top_up) and the largest max_failed accepted:
# each failure costs a tree query and a Python iteration; 10^6 in a row took 30 s here
# (accept_until_failed against a full packing, the machine shared), once per event.
INSERTION_MODES = ("sweep", "until_failed", "keep_full")
MAX_FAILED_LIMIT = 1_000_000




@dataclass(frozen=True)
class SpeciesConfig(_Spheres):
    """Flowing particles; base and funnel particles use the same species (thesis §3.2)."""

    diameter: float = 6.0e-4
    """particle diameter d, m (thesis table 3.2 prints 0.006; 0.6 mm is correct,
    docs/design.md §2)"""
    density: float = 1442.0
    """material density rho, kg/m^3"""
    collision_time: float = 4.0e-4
    """binary collision time t_c, s"""
    restitution: float = 0.6
    """normal coefficient of restitution e_n, 1"""
    friction: float = 0.5
    """Coulomb friction coefficient mu_c, 1"""
    kt_over_kn: float = 2.0 / 7.0
    """tangential / normal stiffness ratio, 1"""
    gt_over_gn: float = 2.0 / 7.0
    """tangential / normal dissipation ratio, 1"""


@dataclass(frozen=True)
class DomainConfig:
    """Plate frame: x down-slope, y across, z normal to the plate (thesis table 3.1)."""

    x: tuple[float, float] = (-0.021, 0.25)
    """x range, m; free particles leaving it are removed"""
    y: tuple[float, float] = (0.0, 0.15)
    """y range, m; free particles leaving it are removed"""
    z: tuple[float, float] = (0.0, 0.069)
    """z range, m; the rough base sits at z = z[0]"""
    inclination_deg: float = 26.7
    """plate inclination zeta, degrees"""
    gravity: float = 9.81
    """magnitude of gravity g, m/s^2; in the plate frame (g sin zeta, 0, -g cos zeta)"""


@dataclass(frozen=True)
class FunnelConfig:
    """Funnel of fixed particles in rings, axis along gravity (thesis §3.3, Fig. 3.2a)."""

    outlet_diameter: float = 0.015
    """clear outlet diameter D, m (ring particle centres sit at D/2 + r)"""
    fall_height: float = 0.05
    """falling height H_f of the outlet centre above the plate, m (see fall_height_reference)"""
    fall_height_reference: str = "vertical"
    """"vertical": H_f is the drop along gravity from the outlet centre to the plate, so a
    particle leaving at rest hits with sqrt(2 g H_f) (5.14); "normal": H_f is the outlet's
    distance z from the plate, as in the MercuryDPM GranularJet driver (drop = H_f/cos zeta)"""
    growth_angle_deg: float = 60.0
    """growth angle a between funnel wall and axis, degrees"""
    n_rings: int = 25
    """number of rings n_z (particles along the funnel side)"""
    origin_x: float = 0.0
    """x of the funnel's top centre O, m (thesis: the beginning of the plate)"""
    origin_y: float | None = None
    """y of O, m; absent = mid-width"""
    fill_fraction: float = 0.33
    """top fraction of the funnel height kept filled by insertion, 1"""
    insertion_attempts: int = 400
    """random candidate positions tried per insertion event ("sweep"), per round ("keep_full"), 1"""
    insertion: str = "sweep"
    """how an event inserts into the fill region (docs/flux.md): "sweep" tries
    insertion_attempts random positions, all checked at once; "until_failed" tries positions one
    at a time until max_failed + 1 in a row have failed (MercuryDPM's InsertionBoundary, the
    thesis's driver: max_failed = 1 every time step); "keep_full" repeats sweeps until one
    inserts nothing, so the fill region is saturated with random insertion after every event"""
    max_failed: int = 1
    """"until_failed": consecutive failed positions allowed before an event stops, 1"""
    remove_below_outlet: float | None = None
    """remove free particles whose centre has fallen this far below the outlet plane (along
    gravity), m; absent = never (the jet falls onto the plate). For funnel-only studies"""


@dataclass(frozen=True)
class BaseConfig:
    """Rough base: random non-overlapping fixed particles at z = z0, planar wall below (§3.4)."""

    rough: bool = True
    """build the rough base of fixed particles (false: flat planar wall only)"""
    coverage: float = 0.50
    """target areal coverage of the base (projected disc area / plate area), 1"""
    attempts_per_particle: int = 100
    """random-placement candidates per target base particle before giving up, 1"""


@dataclass(frozen=True)
class RunConfig:
    duration: float = 3.0
    """simulated time, s"""
    timestep: float | None = None
    """time step, s; absent = t_c/50 (docs/design.md §2)"""
    seed: int = 1
    """seed for the base and for insertion (numpy PCG64)"""
    boundary_every: int = 25
    """time steps between insertion/removal/diagnostics events, 1"""
    threads: int = 0
    """numba threads for the solver's kernels; 0 = numba's default (all cores). On a shared,
    oversubscribed machine 1 can be far faster than a parallel region waiting for a busy core"""


@dataclass(frozen=True)
class OutputConfig:
    """Intervals in simulated seconds; 0 disables a writer."""

    data_interval: float = 0.01
    """MercuryDPM .data (positions, velocities), s"""
    fstat_interval: float = 0.0
    """MercuryDPM .fstat (contacts), s"""
    ene_interval: float = 0.001
    """MercuryDPM .ene (energies), s"""
    snapshot_interval: float = 0.01
    """native snapshots snapshots/snap_NNNNNN.npz (incl. contacts), s"""
    vtk_interval: float = 0.01
    """ParaView particles vtk/particles_NNNNNN.vtu + particles.pvd, s"""
    diagnostics_interval: float = 0.001
    """diagnostics.csv row, s"""
    flux_sections: tuple[float, ...] = (0.05, 0.10, 0.15)
    """x positions of the cross-sections for the particle flux (5.10), m"""
    flux_slab_width: float = 0.0025
    """width of the slab around each section used to estimate the flux, m"""
    jet_probe_height: float | None = None
    """height above the plate of the plane where jet particles' speed is taken on their first
    arrival, m; absent = 1.5 d (just above contact with the base, whose centres are at z0)"""
    column_band: tuple[float, float] = (0.005, 0.02)
    """heights above the plate between which the falling column's speed and radius are
    measured (diagnostics column_speed_m_s, column_radius_m), m: below the outlet, above the
    pile that forms under the jet"""
    name: str = "jet"
    """file stem of the MercuryDPM files (jet.data, jet.fstat, ...)"""


@dataclass(frozen=True)
class CheckpointConfig:
    interval: float = 0.05
    """checkpoint every this much simulated time, s (0: only at the end)"""
    wall_interval: float = 900.0
    """also checkpoint after this much wall time since the last one, s (0: off)"""


@dataclass(frozen=True)
class JetConfig:
    species: SpeciesConfig = field(default_factory=SpeciesConfig)
    domain: DomainConfig = field(default_factory=DomainConfig)
    funnel: FunnelConfig = field(default_factory=FunnelConfig)
    base: BaseConfig = field(default_factory=BaseConfig)
    run: RunConfig = field(default_factory=RunConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)

    # -- derived quantities used by the scenario and by validation -----------------
    @property
    def timestep(self) -> float:
        """time step, s"""
        return (self.run.timestep if self.run.timestep is not None
                else self.species.collision_time / 50.0)

    @property
    def total_steps(self) -> int:
        return int(round(self.run.duration / self.timestep))

    @property
    def zeta(self) -> float:
        """inclination, rad"""
        return math.radians(self.domain.inclination_deg)

    @property
    def gravity_vector(self) -> tuple[float, float, float]:
        """(g sin zeta, 0, -g cos zeta), m/s^2 (2.67)"""
        g = self.domain.gravity
        return (g * math.sin(self.zeta), 0.0, -g * math.cos(self.zeta))

    @property
    def funnel_origin(self) -> tuple[float, float]:
        y0, y1 = self.domain.y
        oy = self.funnel.origin_y if self.funnel.origin_y is not None else 0.5 * (y0 + y1)
        return (self.funnel.origin_x, oy)

    @property
    def jet_probe_height(self) -> float:
        h = self.output.jet_probe_height
        return h if h is not None else 1.5 * self.species.diameter


_SECTION_CLASSES = {name: cls for name, cls in get_type_hints(JetConfig).items()}


# ---------------------------------------------------------------------------------------------
# parsing
# ---------------------------------------------------------------------------------------------
def _check_type(name: str, value: Any, tp: Any, errors: list[str]) -> Any:
    """Coerce ``value`` to the annotated type ``tp`` or record an error; returns the value."""
    s = str(tp)
    optional = "None" in s
    if value is None:
        if optional:
            return None
        errors.append(f"{name}: missing value")
        return None
    base = s.replace(" | None", "")
    if base in ("float", "<class 'float'>"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            errors.append(f"{name}: expected a number, got {value!r} ({type(value).__name__})")
            return None
        return float(value)
    if base in ("int", "<class 'int'>"):
        if isinstance(value, bool) or not isinstance(value, int):
            errors.append(f"{name}: expected an integer, got {value!r} ({type(value).__name__})")
            return None
        return int(value)
    if base in ("bool", "<class 'bool'>"):
        if not isinstance(value, bool):
            errors.append(f"{name}: expected true or false, got {value!r}")
            return None
        return value
    if base in ("str", "<class 'str'>"):
        if not isinstance(value, str):
            errors.append(f"{name}: expected a string, got {value!r}")
            return None
        return value
    if base == "tuple[float, float]":
        ok = (isinstance(value, (list, tuple)) and len(value) == 2
              and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))
        if not ok:
            errors.append(f"{name}: expected [lo, hi] (two numbers), got {value!r}")
            return None
        return (float(value[0]), float(value[1]))
    if base == "tuple[float, ...]":
        ok = isinstance(value, (list, tuple)) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        if not ok:
            errors.append(f"{name}: expected a list of numbers, got {value!r}")
            return None
        return tuple(float(v) for v in value)
    raise TypeError(f"unsupported config type {tp} for {name}")  # programming error


def _merge(dst: dict, src: dict) -> dict:
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in dst.items()}
    for k, v in src.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = {**out[k], **v}
        else:
            out[k] = v
    return out


def parse_override(text: str) -> dict:
    """``"funnel.fall_height=0.075"`` -> ``{"funnel": {"fall_height": 0.075}}``.

    The value is parsed as a TOML value (numbers, booleans, ``[a, b]`` lists, quoted strings);
    anything that is not valid TOML is taken as a bare string.
    """
    if "=" not in text:
        raise ConfigError([f"--set {text!r}: expected section.key=value"])
    key, raw = text.split("=", 1)
    key = key.strip()
    parts = key.split(".")
    if len(parts) != 2 or not all(parts):
        raise ConfigError([f"--set {text!r}: key must be section.key (e.g. funnel.fall_height)"])
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return {parts[0]: {parts[1]: value}}


def list_presets() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


def preset_path(name: str) -> Path:
    p = PRESET_DIR / f"{name}.toml"
    if not p.is_file():
        raise ConfigError([f"preset {name!r} not found (available: {', '.join(list_presets())})"])
    return p


def preset_description(name: str) -> str:
    """First comment line of a preset file."""
    for line in preset_path(name).read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError([f"config file {str(path)!r} not found"]) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError([f"{path}: not valid TOML: {exc}"]) from None


def config_from_dict(data: dict) -> JetConfig:
    """Build and validate a :class:`JetConfig` from a nested dict (as read from TOML)."""
    errors: list[str] = []
    sections = {}
    for sec, value in data.items():
        if sec not in _SECTION_CLASSES:
            errors.append(f"unknown section [{sec}] (allowed: {', '.join(_SECTION_CLASSES)})")
            continue
        if not isinstance(value, dict):
            errors.append(f"[{sec}] must be a table, got {value!r}")
            continue
        cls = _SECTION_CLASSES[sec]
        hints = get_type_hints(cls)
        kwargs = {}
        for key, v in value.items():
            if key not in hints:
                errors.append(f"unknown key {sec}.{key} (allowed: {', '.join(hints)})")
                continue
            coerced = _check_type(f"{sec}.{key}", v, hints[key], errors)
            if coerced is not None:
                kwargs[key] = coerced
        sections[sec] = cls(**kwargs)
    cfg = JetConfig(**sections)
    try:  # report range/consistency problems of the valid keys together with the rest
        validate(cfg)
    except ConfigError as exc:
        errors += exc.errors
    if errors:
        raise ConfigError(errors)
    return cfg


def load_config(path: str | Path | None = None, preset: str | None = None,
                overrides: list[str] | tuple[str, ...] = ()) -> JetConfig:
    """Merge preset < file < overrides, then parse and validate (raises ConfigError)."""
    data: dict = {}
    if preset is not None:
        data = _merge(data, _read_toml(preset_path(preset)))
    if path is not None:
        data = _merge(data, _read_toml(Path(path)))
    for o in overrides:
        data = _merge(data, parse_override(o))
    return config_from_dict(data)


# ---------------------------------------------------------------------------------------------
# validation: ranges, then physical consistency
# ---------------------------------------------------------------------------------------------
def _range(errors, name, value, lo=None, hi=None, lo_open=True, hi_open=False):
    """Collect granjet's range message for `name` (None: the key is absent, nothing to check)."""
    if value is None:
        return
    msg = range_message(name, value, lo, hi, lo_open=lo_open, hi_open=hi_open)
    if msg is not None:
        errors.append(msg)


def funnel_geometry(cfg: JetConfig) -> dict:
    """Derived funnel quantities (plate frame, SI): see dpm.jet.funnel_ring_positions."""
    f, d = cfg.funnel, cfg.species.diameter
    r = 0.5 * d
    a, zeta = math.radians(f.growth_angle_deg), cfg.zeta
    ring_radii = [0.5 * f.outlet_diameter + (f.n_rings - 1 - k) * d * math.sin(a) + r
                  for k in range(f.n_rings)]  # k = 0 is the top ring
    height = (f.n_rings - 1) * d * math.cos(a)  # axial distance top ring -> outlet ring
    ox, oy = cfg.funnel_origin
    up = (-math.sin(zeta), 0.0, math.cos(zeta))  # unit vector against gravity
    if f.fall_height_reference == "vertical":
        drop = f.fall_height
    else:
        drop = f.fall_height / math.cos(zeta)
    outlet_z = drop * math.cos(zeta) + cfg.domain.z[0]
    outlet_x = ox - height * up[0]
    top = (ox, oy, outlet_z + height * up[2])
    outlet = (outlet_x, oy, outlet_z)
    impact = (outlet_x + drop * math.sin(zeta), oy, cfg.domain.z[0])
    # extent of the funnel particles: ring k is a circle of radius R_k about outlet + s_k up,
    # in the plane spanned by e1 = (cos zeta, 0, sin zeta) and e2 = y
    lo = [math.inf] * 3
    hi = [-math.inf] * 3
    for k, rk in enumerate(ring_radii):
        s_k = (f.n_rings - 1 - k) * d * math.cos(a)
        c = (outlet_x + s_k * up[0], oy, outlet_z + s_k * up[2])
        half = (rk * math.cos(zeta) + r, rk + r, rk * math.sin(zeta) + r)
        for i in range(3):
            lo[i] = min(lo[i], c[i] - half[i])
            hi[i] = max(hi[i], c[i] + half[i])
    ext = {ax: (lo[i], hi[i]) for i, ax in enumerate("xyz")}
    return dict(ring_radii=ring_radii, height=height, top=top, outlet=outlet, impact=impact,
                drop=drop, up=up, extent=ext)


def validate(cfg: JetConfig) -> None:
    errors: list[str] = []
    s, dom, f, b, run, out, ck = (cfg.species, cfg.domain, cfg.funnel, cfg.base, cfg.run,
                                  cfg.output, cfg.checkpoint)
    _range(errors, "species.diameter", s.diameter, 0.0, 1.0)
    _range(errors, "species.density", s.density, 0.0, 1e5)
    _range(errors, "species.collision_time", s.collision_time, 0.0, 1.0)
    _range(errors, "species.restitution", s.restitution, 0.0, 1.0)
    _range(errors, "species.friction", s.friction, 0.0, 10.0, lo_open=False)
    _range(errors, "species.kt_over_kn", s.kt_over_kn, 0.0, 10.0, lo_open=False)
    _range(errors, "species.gt_over_gn", s.gt_over_gn, 0.0, 10.0, lo_open=False)
    for ax in "xyz":
        lo, hi = getattr(dom, ax)
        if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
            errors.append(f"domain.{ax} = [{lo:g}, {hi:g}]: need lo < hi")
    _range(errors, "domain.inclination_deg", dom.inclination_deg, 0.0, 90.0,
           lo_open=False, hi_open=True)
    _range(errors, "domain.gravity", dom.gravity, 0.0, 1e3, lo_open=False)
    _range(errors, "funnel.outlet_diameter", f.outlet_diameter, 0.0, 10.0)
    _range(errors, "funnel.fall_height", f.fall_height, 0.0, 100.0)
    if f.fall_height_reference not in ("vertical", "normal"):
        errors.append(f"funnel.fall_height_reference = {f.fall_height_reference!r}; "
                      "allowed 'vertical', 'normal'")
    _range(errors, "funnel.growth_angle_deg", f.growth_angle_deg, 0.0, 90.0,
           lo_open=False, hi_open=True)
    if f.n_rings < 2:
        errors.append(f"funnel.n_rings = {f.n_rings} is out of range; allowed >= 2")
    _range(errors, "funnel.fill_fraction", f.fill_fraction, 0.0, 1.0)
    if f.insertion_attempts < 1:
        errors.append(f"funnel.insertion_attempts = {f.insertion_attempts}; allowed >= 1")
    if f.insertion not in INSERTION_MODES:
        errors.append(f"funnel.insertion = {f.insertion!r}; allowed "
                      + ", ".join(repr(m) for m in INSERTION_MODES))
    if not 0 <= f.max_failed <= MAX_FAILED_LIMIT:
        errors.append(f"funnel.max_failed = {f.max_failed}; allowed [0, {MAX_FAILED_LIMIT}]")
    _range(errors, "funnel.remove_below_outlet", f.remove_below_outlet, 0.0, 100.0)
    _range(errors, "base.coverage", b.coverage, 0.0, RSA_JAMMING_COVERAGE, hi_open=True)
    if b.attempts_per_particle < 1:
        errors.append(f"base.attempts_per_particle = {b.attempts_per_particle}; allowed >= 1")
    _range(errors, "run.duration", run.duration, 0.0, 1e6)
    _range(errors, "run.timestep", run.timestep, 0.0, 1.0)
    if run.seed < 0:
        errors.append(f"run.seed = {run.seed}; allowed >= 0")
    import numba
    if not 0 <= run.threads <= numba.config.NUMBA_NUM_THREADS:
        errors.append(f"run.threads = {run.threads}; allowed [0, {numba.config.NUMBA_NUM_THREADS}] "
                      "(0 = numba's default)")
    if run.boundary_every < 1:
        errors.append(f"run.boundary_every = {run.boundary_every}; allowed >= 1")
    for k in ("data_interval", "fstat_interval", "ene_interval", "snapshot_interval",
              "vtk_interval", "diagnostics_interval"):
        _range(errors, f"output.{k}", getattr(out, k), 0.0, 1e6, lo_open=False)
    _range(errors, "output.flux_slab_width", out.flux_slab_width, 0.0, 10.0)
    _range(errors, "output.jet_probe_height", out.jet_probe_height, 0.0, 100.0)
    if not (len(out.column_band) == 2 and 0.0 <= out.column_band[0] < out.column_band[1]):
        errors.append(f"output.column_band = {list(out.column_band)} m; allowed [lo, hi] with "
                      "0 <= lo < hi")
    if not out.name or any(c in out.name for c in "/\\ \t"):
        errors.append(f"output.name = {out.name!r}: must be a plain file stem")
    _range(errors, "checkpoint.interval", ck.interval, 0.0, 1e6, lo_open=False)
    _range(errors, "checkpoint.wall_interval", ck.wall_interval, 0.0, 1e9, lo_open=False)
    if errors:
        raise ConfigError(errors)

    # physical consistency (only meaningful once every value is in range)
    d = s.diameter
    if cfg.timestep > s.collision_time / 10.0:
        errors.append(f"run.timestep = {cfg.timestep:g} s exceeds "
                      f"t_c/10 = {s.collision_time / 10:g} s "
                      "(species.collision_time/10); the contact would be under-resolved")
    if f.outlet_diameter <= 2.0 * d:
        errors.append(f"funnel.outlet_diameter = {f.outlet_diameter:g} m must exceed two particle "
                      f"diameters (2 d = {2 * d:g} m)")
    for ax, v in zip("xy", cfg.funnel_origin):
        lo, hi = getattr(dom, ax)
        if not lo <= v <= hi:
            errors.append(f"funnel.origin_{ax} = {v:g} m lies outside "
                          f"domain.{ax} = [{lo:g}, {hi:g}]")
    # ranges are valid here, so the geometry is computable
    geo = funnel_geometry(cfg)
    for ax in "xyz":
        lo, hi = getattr(dom, ax)
        elo, ehi = geo["extent"][ax]
        if elo < lo or ehi > hi:
            errors.append(
                f"funnel does not fit in domain.{ax} = [{lo:g}, {hi:g}] m: its particles span "
                f"[{elo:.4g}, {ehi:.4g}] m (reduce funnel.n_rings/outlet_diameter/fall_height or "
                "enlarge the domain)")
    if geo["outlet"][2] - geo["ring_radii"][-1] * math.sin(cfg.zeta) - 0.5 * d < dom.z[0] + 2 * d:
        errors.append(f"funnel.fall_height = {f.fall_height:g} m puts the outlet within two "
                      "particle diameters of the plate")
    if not dom.x[0] <= geo["impact"][0] <= dom.x[1]:
        errors.append(f"the jet hits the plate at x = {geo['impact'][0]:.4g} m, outside domain.x")
    for xs in out.flux_sections:
        if not dom.x[0] <= xs <= dom.x[1]:
            errors.append(f"output.flux_sections contains x = {xs:g} m outside domain.x = "
                          f"[{dom.x[0]:g}, {dom.x[1]:g}]")
    dt = cfg.timestep
    for k in ("data_interval", "fstat_interval", "ene_interval", "snapshot_interval",
              "vtk_interval", "diagnostics_interval"):
        v = getattr(out, k)
        if 0 < v < run.boundary_every * dt * (1 - 1e-9):
            errors.append(f"output.{k} = {v:g} s is shorter than one event interval "
                          f"(run.boundary_every * dt = {run.boundary_every * dt:g} s)")
    if errors:
        raise ConfigError(errors)


# ---------------------------------------------------------------------------------------------
# writing (the resolved configuration is saved in every run directory)
# ---------------------------------------------------------------------------------------------
def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)  # round-trips exactly
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(v)


def to_toml(cfg: JetConfig) -> str:
    """Complete TOML text for ``cfg``; ``load_config`` of it gives back an equal config."""
    lines = []
    for sec in _SECTION_CLASSES:
        lines.append(f"[{sec}]")
        for k, v in dataclasses.asdict(getattr(cfg, sec)).items():
            if v is not None:  # absent = default/derived
                lines.append(f"{k} = {_toml_value(v)}")
        lines.append("")
    return "\n".join(lines)


def to_dict(cfg: JetConfig) -> dict:
    return dataclasses.asdict(cfg)
