"""Sweep cases: typed, frozen configs for both models and their identity.

A case is a frozen dataclass (:class:`SweCase`, :class:`DpmCase`); its identity is its whole
config (:func:`case_config`, :func:`case_id`). Running a case is :mod:`studies.runners`, its
files and their status :mod:`studies.store`, the sweep's metrics Dataset :mod:`studies.gather`.
The phase-diagram classes come from :func:`compare.metrics.regime`, the same rule for both
models' Fields.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, replace
from dataclasses import fields as dc_fields

from granjet.errors import ConfigError, check_range


def _check(name, value, lo, hi, units=""):
    """Range check of a case parameter, open at both ends (granjet.errors.check_range)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name} = {value!r} is not allowed: must be a real number")
    check_range(name, value, lo, hi, lo_open=True, hi_open=True, units=units)


# ----------------------------------------------------------------------------- configs
ENGINES = ("granjet", "lammps")
"""the particle codes a DpmCase can run on (DpmCase.engine)"""


@dataclass(frozen=True)
class SweCase:
    """A shallow-flow jet case run to a steady state (``swe.jet`` + ``swe.solve``).

    inclination_deg: plate angle zeta [deg], in (0, 60).
    fall_height_m: fall height H_f [m], in (0, 10).
    nozzle_diameter_m: funnel outlet D [m], in (0, 1).
    cell_size_m: grid spacing [m], in (0, 0.05).
    x_range, y_range: plate extent [m]; the default plate is the thesis's table 3.1 plate
        lengthened to 0.45 m down-slope so that teardrops close on it (studies/swe_jet.py).
    impact_x, impact_y: centre of the jet's impact ellipse [m] (None: mid-plate across).
    t_end: longest simulated time [s]; steady_tol [1/s], steady_interval [s]: swe.solve's
        steady-state stop.
    friction: a law by name, ``"closure"`` (the law calibrated from our DPM chute flows,
        reference/closure/; docs/closure.md) or ``"illustrative"`` (the hand-picked
        Pouliquen-Forterre set), ``"default"`` (swe.jet's DEFAULT_FRICTION: the calibrated law
        where the repository holds it), or the parameters themselves: 5 numbers, a
        Pouliquen-Forterre law (delta1, delta2, delta3 [deg], beta [1], L [m]), or 4, a Pouliquen
        law (delta1, delta2 [deg], beta [1], L [m]; no offset). Stored resolved
        (:func:`friction_params`), so a case's id changes with the law's parameters, never
        only with its name.
    series: label of the case family in the metrics Dataset ("swe": the phase-diagram plate;
        "swe_dpm_plate": the DPM case's plate and grid, for the side-by-side comparison).
    max_steps: step budget; None: 25 t_end / cell_size_m (5x the most any default case needs:
        4,000-13,000 steps for 4 s at 2 mm). A run whose time step collapses fails fast with
        swe.solve's RuntimeError instead of holding a worker for hours.
    convergence: also run at twice the cell size; the difference of the metrics is their
        grid-convergence uncertainty (compare.metrics.grid_spread).
    matched_to: the DPM jet this case is matched to: a DPM run or reference folder, or
        ``"dpm-case:<case_id>"`` (:func:`partner_ref`), the DPM case of the same sweep whose
        run directory ``ROOT/cases/<case_id>/run`` and coarse-grained phi (its metrics.json)
        the runner reads at run time. The jet then comes from ``swe.jet.from_dpm`` (the
        DPM's plate, impact point, measured flux, impact speed and jet radius), and the
        plate and impact fields above are not used (friction is).
    """
    inclination_deg: float
    fall_height_m: float
    nozzle_diameter_m: float = 0.015
    cell_size_m: float = 2e-3
    x_range: tuple = (-0.021, 0.45)
    y_range: tuple = (0.0, 0.15)
    impact_x: float = 0.03
    impact_y: float | None = None
    t_end: float = 4.0
    steady_tol: float = 0.02
    steady_interval: float = 0.1
    friction: tuple | str = "default"
    series: str = "swe"
    max_steps: int | None = None
    convergence: bool = False
    matched_to: str | None = None

    model = "swe"

    def __post_init__(self):
        _check("inclination_deg", self.inclination_deg, 0.0, 60.0, "deg")
        _check("fall_height_m", self.fall_height_m, 0.0, 10.0, "m")
        _check("nozzle_diameter_m", self.nozzle_diameter_m, 0.0, 1.0, "m")
        _check("cell_size_m", self.cell_size_m, 0.0, 0.05, "m")
        _check("t_end", self.t_end, 0.0, 1e4, "s")
        _check("steady_tol", self.steady_tol, 0.0, 1e6, "1/s")
        _check("steady_interval", self.steady_interval, 0.0, self.t_end + 1e-12, "s")
        for nm in ("x_range", "y_range"):
            r = getattr(self, nm)
            if len(r) != 2 or not r[1] > r[0]:
                raise ConfigError(f"{nm} = {r!r} must be (lo, hi) with hi > lo [m]")
        if self.matched_to is not None and not (isinstance(self.matched_to, str)
                                                and self.matched_to not in ("", PARTNER_PREFIX)):
            raise ConfigError(f"matched_to = {self.matched_to!r} must be a DPM run folder or "
                              f"'{PARTNER_PREFIX}<case_id>'")
        if self.max_steps is not None and not (isinstance(self.max_steps, int)
                                               and self.max_steps >= 1):
            raise ConfigError(f"max_steps = {self.max_steps!r} must be an integer >= 1")
        object.__setattr__(self, "x_range", tuple(float(v) for v in self.x_range))
        object.__setattr__(self, "y_range", tuple(float(v) for v in self.y_range))
        object.__setattr__(self, "friction", friction_params(self.friction))


@dataclass(frozen=True)
class DpmCase:
    """A DPM jet run (``dpm.runner``) at a preset's scale, coarse-grained onto a depth grid.

    inclination_deg [deg], fall_height_m [m]: set ``domain.inclination_deg`` and
        ``funnel.fall_height``; nozzle_diameter_m [m]: ``funnel.outlet_diameter`` (None: the
        preset's). The domain's z extent is raised when the funnel would not fit under it.
    preset: dpm preset ("quick", "smoke", "thesis-steady", ...); overrides: more
        ``table.key=value`` settings (dpm.config layering); duration_s [s]: run.duration
        (None: the preset's).
    threads: numba threads of the run (1: one worker per core does the parallelism).
    cg_width_per_d, cg_dx_per_d: coarse-graining width and grid spacing in particle
        diameters (thesis: w = 2.5 mm = 4.17 d, 1 mm = 1.67 d cells).
    average_from: fraction of the run after which snapshots are time-averaged, in [0, 1).
    z_cut_per_d: particles more than this many diameters above the base (the funnel's contents
        and the falling jet) are left out of the depth average.
    min_count: cells with fewer particles (thesis 5.13) are left out of the steady-state
        error maps (5.12) only [1]; the Fields mask only cells with no flow, and
        compare.metrics' wetness rule (a depth in particle diameters) tells thin from dry.
    n_windows: independent time windows of the averaging interval whose metrics give the
        error bars (compare.metrics.spread) [1], >= 2.
    phi: typical volume fraction for h = Z nu / phi (5.1), or "auto" (5.5) over ``phi_box``,
        falling back to ``phi_fallback`` (the thesis's 0.516) when no cell there qualifies.
    phi_box: (x0, x1, y0, y1) [m]; None: 20-60 mm down-slope of the jet's impact point, within
        20 mm of the centreline (where the quick preset's flow is; the thesis's box
        0.10-0.15 x 0.05-0.10 m lies off its plate).
    column_fraction: the falling-column rule (compare.coarse_grain.column_vz): below z_cut,
        free particles falling faster than this fraction of the jet's plate-normal impact
        speed are the column, not the layer, and are left out [1], in [0, 1]; 0 keeps them.
    base_layer_per_d: the basal layer whose velocity is u_base (the stagnation point's
        u reversal), in particle diameters above the base.
    engine: which code runs the particles: ``"granjet"`` (ours, dpm.runner) or ``"lammps"``
        (the jet exported by dpm.lammps and run by LAMMPS on ``threads`` MPI ranks; its dumps
        read back through dpm.io.lammps, reduced the same way). Left out of the case's identity
        when "granjet", so the ids of earlier cases stay.
    The stagnation point is compare.metrics' flow-based one (the u reversal on the
    centreline nearest the impact point of dpm.config.funnel_geometry), as for shallow flow.
    """
    inclination_deg: float
    fall_height_m: float
    nozzle_diameter_m: float | None = None
    preset: str = "quick"
    overrides: tuple = ("output.vtk_interval=0", "output.data_interval=0",
                        "output.fstat_interval=0", "output.ene_interval=0")
    duration_s: float | None = None
    threads: int = 1
    cg_width_per_d: float = 4.17
    cg_dx_per_d: float = 5.0 / 3.0
    average_from: float = 0.6
    z_cut_per_d: float = 15.0
    min_count: float = 10.0
    n_windows: int = 4
    phi: str | float = "auto"
    phi_fallback: float = 0.516
    phi_box: tuple | None = None
    series: str = "dpm"
    engine: str = "granjet"
    column_fraction: float = 0.6
    base_layer_per_d: float = 2.0

    model = "dpm"

    def __post_init__(self):
        _check("inclination_deg", self.inclination_deg, 0.0, 60.0, "deg")
        _check("fall_height_m", self.fall_height_m, 0.0, 10.0, "m")
        if self.nozzle_diameter_m is not None:
            _check("nozzle_diameter_m", self.nozzle_diameter_m, 0.0, 1.0, "m")
        if self.duration_s is not None:
            _check("duration_s", self.duration_s, 0.0, 1e6, "s")
        if not (isinstance(self.threads, int) and self.threads >= 1):
            raise ConfigError(f"threads = {self.threads!r} must be an integer >= 1")
        _check("cg_width_per_d", self.cg_width_per_d, 0.0, 100.0)
        _check("cg_dx_per_d", self.cg_dx_per_d, 0.0, 100.0)
        check_range("average_from", self.average_from, 0.0, 1.0, hi_open=True)
        _check("z_cut_per_d", self.z_cut_per_d, 0.0, 1e4)
        check_range("min_count", self.min_count, 0.0, None)
        check_range("column_fraction", self.column_fraction, 0.0, 1.0)
        _check("base_layer_per_d", self.base_layer_per_d, 0.0, 100.0)
        if not (isinstance(self.n_windows, int) and 2 <= self.n_windows <= 100):
            raise ConfigError(f"n_windows = {self.n_windows!r} is outside the allowed range "
                              "[2, 100] (an integer)")
        if not (self.phi == "auto" or (isinstance(self.phi, float) and 0 < self.phi < 1)):
            raise ConfigError(f"phi = {self.phi!r} must be 'auto' or a float in (0, 1)")
        _check("phi_fallback", self.phi_fallback, 0.0, 1.0)
        if self.phi_box is not None:
            if len(self.phi_box) != 4:
                raise ConfigError(f"phi_box = {self.phi_box!r} must be (x0, x1, y0, y1) [m]")
            object.__setattr__(self, "phi_box", tuple(float(v) for v in self.phi_box))
        object.__setattr__(self, "overrides", tuple(str(o) for o in self.overrides))
        if self.engine not in ENGINES:
            raise ConfigError(f"engine = {self.engine!r} is not allowed: must be one of "
                              f"{', '.join(map(repr, ENGINES))}")

    # -- the resolved DPM configuration (validated by dpm.config before any work)
    def config(self):
        from dpm import config as C

        ov = [f"domain.inclination_deg={self.inclination_deg!r}",
              f"funnel.fall_height={self.fall_height_m!r}"]
        if self.nozzle_diameter_m is not None:
            ov.append(f"funnel.outlet_diameter={self.nozzle_diameter_m!r}")
        if self.duration_s is not None:
            ov.append(f"run.duration={self.duration_s!r}")
        ov += list(self.overrides)
        # a higher fall height lifts the funnel: raise the domain's top to keep it inside
        base = C.load_config(preset=self.preset)
        trial = replace(base, domain=replace(base.domain, inclination_deg=self.inclination_deg),
                        funnel=replace(base.funnel, fall_height=self.fall_height_m,
                                       outlet_diameter=self.nozzle_diameter_m
                                       or base.funnel.outlet_diameter))
        top = C.funnel_geometry(trial)["extent"]["z"][1] + 2 * base.species.diameter
        if top > base.domain.z[1]:
            ov.insert(0, f"domain.z=[{base.domain.z[0]!r}, {round(top, 4)!r}]")
        return C.load_config(preset=self.preset, overrides=ov)


PARTNER_PREFIX = "dpm-case:"
"""``SweCase.matched_to`` prefix naming a DPM case of the same sweep (:func:`partner_ref`)."""


def partner_ref(case: DpmCase) -> str:
    """``SweCase.matched_to`` value of the DPM case ``case``'s shallow-flow partner."""
    return PARTNER_PREFIX + case_id(case)


def partner_id(case: SweCase) -> str | None:
    """The case_id of the DPM case a shallow-flow case is matched to, or None."""
    ref = case.matched_to
    return ref[len(PARTNER_PREFIX):] if ref and ref.startswith(PARTNER_PREFIX) else None


def friction_params(friction) -> tuple:
    """A friction law (a name of swe.jet.FRICTION_LAWS, ``"default"``, or its parameters) as
    the tuple a case stores: ``("pouliquen_forterre", d1, d2, d3, beta, L)`` or
    ``("pouliquen", d1, d2, beta, L, gamma)`` (angles in deg, L in m, gamma Weinhart et al.'s
    offset)."""
    if isinstance(friction, str):
        from swe.jet import DEFAULT_FRICTION, FRICTION_LAWS
        if friction == "default":
            law = DEFAULT_FRICTION
        elif friction in FRICTION_LAWS:
            law = FRICTION_LAWS[friction]
        else:
            raise ConfigError(f"friction = {friction!r} is not allowed: must be one of "
                              f"{sorted(FRICTION_LAWS) + ['default']} or the law's parameters")
        if hasattr(law, "delta3_deg"):
            return ("pouliquen_forterre", law.delta1_deg, law.delta2_deg, law.delta3_deg,
                    law.beta, law.L)
        return ("pouliquen", law.delta1_deg, law.delta2_deg, law.beta, law.L, law.gamma)
    f = tuple(friction)
    if f and f[0] in ("pouliquen_forterre", "pouliquen"):
        kind, f = f[0], f[1:]
    else:
        kind = {5: "pouliquen_forterre", 4: "pouliquen"}.get(len(f))
    if kind == "pouliquen" and len(f) == 4:
        f = (*f, 0.0)                      # Pouliquen's own law: no offset
    n = {"pouliquen_forterre": 5, "pouliquen": 5}.get(kind)
    if n is None or len(f) != n:
        raise ConfigError(f"friction = {friction!r} is not allowed: must be a law's name, 5 "
                          "numbers (Pouliquen-Forterre: delta1, delta2, delta3 [deg], beta, L [m]) "
                          "or 4 (Pouliquen: delta1, delta2 [deg], beta, L [m])")
    return (kind, *(float(v) for v in f))


def friction_law(params: tuple):
    """The swe friction law of a case's stored :func:`friction_params` tuple."""
    import swe
    kind, *p = params
    if kind == "pouliquen_forterre":
        d1, d2, d3, beta, L = p
        return swe.PouliquenForterre(d1, d2, d3, beta=beta, L=L)
    d1, d2, beta, L, gamma = p
    return swe.Pouliquen(d1, d2, beta=beta, L=L, gamma=gamma)


def companion_swe(case: DpmCase, **kw) -> SweCase:
    """The side-by-side partner of ``case``: the shallow-flow case on the DPM case's plate
    and coarse-graining grid, matched to the DPM case's own jet (``matched_to =
    partner_ref(case)``: at run time, ``swe.jet.from_dpm`` of its run directory, with its
    measured outlet flux, falling-column speed and radius, impact point and the phi of its
    coarse-graining). The sweep runs it after its partner."""
    from dpm import config as C

    cfg = case.config()
    geo = C.funnel_geometry(cfg)
    d = cfg.species.diameter
    args = dict(inclination_deg=case.inclination_deg, fall_height_m=case.fall_height_m,
                nozzle_diameter_m=cfg.funnel.outlet_diameter, cell_size_m=case.cg_dx_per_d * d,
                x_range=tuple(cfg.domain.x), y_range=tuple(cfg.domain.y),
                impact_x=float(geo["impact"][0]), impact_y=float(geo["impact"][1]),
                series="swe_dpm_plate", convergence=True, matched_to=partner_ref(case))
    args.update(kw)
    return SweCase(**args)


Case = SweCase | DpmCase


def case_config(case) -> dict:
    """JSON-ready config of a case (the identity a rerun compares)."""
    d = asdict(case)
    # options at their defaults are left out, so the ids (the run folders) of cases made
    # before the options existed stay; store.SCHEMA says whether a reduction is current
    for key, default in (("engine", "granjet"), ("column_fraction", 0.6),
                         ("base_layer_per_d", 2.0)):
        if key in d and d[key] == default:
            del d[key]
    d["model"] = case.model
    d["kind"] = type(case).__name__
    return json.loads(json.dumps(d))


def case_id(case) -> str:
    """Readable, unique directory name: series, zeta, H_f, D and a hash of the whole config."""
    h = hashlib.sha1(json.dumps(case_config(case), sort_keys=True).encode()).hexdigest()[:8]
    D = case.nozzle_diameter_m
    dtxt = f"_D{D * 1e3:.1f}mm" if D is not None else ""
    return (f"{case.series}_zeta{case.inclination_deg:.2f}_Hf{case.fall_height_m * 1e3:.1f}mm"
            f"{dtxt}_{h}")


def case_from_config(cfg: dict):
    """Rebuild a case from :func:`case_config` output (metrics.json's ``config``)."""
    cls = {"SweCase": SweCase, "DpmCase": DpmCase}[cfg["kind"]]
    names = {f.name for f in dc_fields(cls)}
    kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in cfg.items() if k in names}
    return cls(**kw)


