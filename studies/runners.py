"""Run one case (either model) into ``ROOT/cases/<case_id>/``: the Dask task of the sweep.

Both models' Fields are measured by the same functions (compare.metrics): the shock metrics,
their error bars (DPM: ``DpmCase.n_windows`` independent time windows, compare.metrics.spread;
shallow flow with ``SweCase.convergence``: the same case at twice the cell size,
compare.metrics.grid_spread) and the regime classes (compare.metrics.regime).
"""
from __future__ import annotations

import json
import math
import time
import traceback
import zipfile
from pathlib import Path

import numpy as np

from granjet.errors import CheckpointError, ConfigError, PhiEstimationError

from .cases import (
    DpmCase,
    SweCase,
    case_config,
    case_id,
    friction_law,
    friction_params,
    partner_id,
)
from .cluster import set_threads
from .store import SCHEMA, case_dir, clear, read_metrics, source_fingerprint, write_json


def _record(case, metrics, reg, wall_s, nozzle_m, errors, extra) -> dict:
    return {"schema": SCHEMA, "status": "done", "case_id": case_id(case), "model": case.model,
            "series": case.series, "config": case_config(case),
            "inclination_deg": case.inclination_deg, "fall_height_m": case.fall_height_m,
            "nozzle_diameter_m": float(nozzle_m), "metrics": metrics.to_dict(),
            "errors": errors, **reg, "wall_s": wall_s, **extra}


# ----------------------------------------------------------------------------- shallow flow
def resolve_match(case: SweCase, root) -> tuple[Path, float | None, dict]:
    """Where a matched case's jet comes from: (DPM run folder, phi or None, what it was
    matched to). A ``"dpm-case:<id>"`` reference is the sweep's DPM case ``<id>``: its run
    directory ``ROOT/cases/<id>/run`` and the phi of its coarse-graining (its metrics.json);
    it must have finished (the sweep runs a paired case after its partner)."""
    pid = partner_id(case)
    if pid is None:
        return Path(case.matched_to), None, {"run_dir": str(case.matched_to),
                                             "fingerprint": source_fingerprint(case.matched_to)}
    pdir = Path(root) / "cases" / pid
    rec = read_metrics(pdir / "metrics.json")
    if rec is None or rec.get("status") != "done" or rec.get("model") != "dpm":
        raise ConfigError(f"matched_to = {case.matched_to!r}: the partner DPM case has not "
                          f"finished ({pdir / 'metrics.json'} is missing or not a finished DPM "
                          "case); run it first (a sweep runs it before its shallow-flow partner)")
    info = {"dpm_case_id": pid, "run_dir": str(pdir / "run"), "phi": rec.get("phi"),
            "phi_source": f"partner's coarse-graining: {rec.get('phi_source')}"}
    return pdir / "run", float(rec["phi"]), info


def _solve_swe(case: SweCase, cell_size_m: float, match=None):
    """Build and run the case's jet; ``match``: :func:`resolve_match`'s result for a matched
    case (the jet from ``swe.jet.from_dpm`` of that run, with the case's friction)."""
    import swe

    friction = friction_law(case.friction)
    if match is not None:
        # the calibrated laws are ones of h / d: a matched case gets its law made of its
        # partner's particles (the quick preset's are twice the thesis's), as swe.from_dpm
        # does for a law it is given by name
        from swe.jet import CALIBRATED
        friction = next((k for k in CALIBRATED if case.friction == friction_params(k)),
                        friction)
        sc = swe.from_dpm(match[0], phi=match[1], cell_size_m=cell_size_m, friction=friction)
    else:
        sc = swe.jet(case.inclination_deg, case.fall_height_m, case.nozzle_diameter_m,
                     x_range=case.x_range, y_range=case.y_range, cell_size_m=cell_size_m,
                     impact_x=case.impact_x, impact_y=case.impact_y, friction=friction)
    sol = sc.solve(case.t_end, n_out=1, steady_tol=case.steady_tol,
                   steady_interval=case.steady_interval, progress=False,
                   max_steps=case.max_steps or int(25 * case.t_end / cell_size_m),
                   attrs={"case_id": case_id(case), "series": case.series})
    return sc, sol


def _matched_record(match, sc) -> dict | None:
    """What a matched case's jet was matched to, for its metrics.json."""
    if match is None:
        return None
    a = sc.attrs
    return {**match[2], "matched_inputs": a.get("matched_inputs"), "phi": a.get("phi"),
            "particle_flux_per_s": a.get("particle_flux_per_s"),
            "particle_flux_drift": a.get("particle_flux_drift"),
            "volume_flux_m3_s": float(sc.volume_flux), "impact_speed_m_s": float(sc.impact_speed),
            "jet_radius_m": float(sc.jet_radius),
            "impact_point_m": [float(sc.impact_x), float(sc.impact_y)]}


def _matched_inflow(match, sc) -> dict:
    """A matched case's own inflow in the DPM's units: particles/s = bulk volume flux x phi /
    particle volume (the headline's inflow row; by construction the partner's measured rate),
    and the phi it was matched with."""
    if match is None:
        return {}
    a = sc.attrs
    vp = math.pi * float(a["particle_diameter_m"]) ** 3 / 6.0
    return {"inflow_particles_per_s": float(sc.volume_flux) * float(a["phi"]) / vp,
            "phi": float(a["phi"])}


def _dpm_kernel(match, root):
    """The coarse-graining kernel of the DPM fields a matched case is compared with: its
    partner's ``ROOT/cases/<id>/fields.nc`` or the matched folder's ``fields.nc`` (a reference
    folder); compare's default kernel for a run directory not yet reduced (what
    ``granjet compare`` would use)."""
    from compare.coarse_grain import CGParams, kernel_params
    from granjet.fields import read_fields

    info = match[2]
    path = (Path(root) / "cases" / info["dpm_case_id"] / "fields.nc" if "dpm_case_id" in info
            else Path(info["run_dir"]) / "fields.nc")
    return kernel_params(read_fields(path)) if path.is_file() else CGParams()


def _seen(fields, kernel):
    """A matched case's last state seen through its DPM's kernel (dims (time=1, y, x)), or
    the last state itself for a case matched to nothing."""
    from compare.coarse_grain import through_kernel

    last = fields.isel(time=-1)
    if kernel is None:
        return fields.isel(time=[-1])
    return through_kernel(last, kernel).expand_dims(time=[float(last["time"])])


def run_swe_case(case: SweCase, root) -> dict:
    """Run a shallow-flow case to its steady state, write fields.nc (its own fields) and
    metrics.json; a case matched to a DPM jet is measured as the particles are, through the
    kernel of their coarse-graining (compare.coarse_grain.through_kernel)."""
    from compare.metrics import grid_spread, regime, shock_metrics
    from granjet.fields import write_netcdf

    d = case_dir(root, case)
    clear(d)
    d.mkdir(parents=True, exist_ok=True)
    threads = set_threads(1)
    t0 = time.perf_counter()
    match = resolve_match(case, root) if case.matched_to else None
    kernel = _dpm_kernel(match, root) if match else None
    sc, sol = _solve_swe(case, case.cell_size_m, match)
    fields = sol.fields.isel(time=[-1])
    seen = _seen(sol.fields, kernel)
    m, s = shock_metrics(seen)
    reg = regime(seen, m)
    errors, coarse = None, None
    if case.convergence:
        _, sol2 = _solve_swe(case, 2 * case.cell_size_m, match)
        coarse = shock_metrics(_seen(sol2.fields, kernel))[0]
        errors = grid_spread(m, coarse)
    write_netcdf(fields, d / "fields.nc")
    rec = _record(case, m, reg, time.perf_counter() - t0, case.nozzle_diameter_m, errors, {
        "summary": s, "error_kind": "grid convergence (2 dx)" if errors else None,
        "metrics_coarse": coarse.to_dict() if coarse else None,
        "steps": int(sol.steps), "t_s": float(sol.t), "steady_time_s": sol.steady_time,
        "steady_rate_per_s": float(sol.steady_rate), "grid": [int(sc.grid.ny), int(sc.grid.nx)],
        "threads": threads, "volume_flux_m3_s": float(sc.volume_flux),
        "impact_speed_m_s": float(sc.impact_speed), "jet_radius_m": float(sc.jet_radius),
        "matched_to": _matched_record(match, sc), **_matched_inflow(match, sc),
        "measured_through_kernel": ({"kernel": kernel.kernel, "width_m": kernel.width,
                                     "cutoff_m": kernel.cutoff} if kernel else None),
        "cell_updates_per_s": float(sol.cell_updates_per_s)})
    write_json(rec, d / "metrics.json")
    return rec


# ----------------------------------------------------------------------------- DPM
DAMAGED = (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError)
"""What reading a damaged checkpoint raises (a truncated or corrupted ``.npz``, a run directory
whose appended files are shorter than its checkpoint says, a state of an older version)."""


def resume_run(run_dir, restart_hint: str):
    """``dpm.runner.JetRun.resume(run_dir)``, or :class:`granjet.errors.CheckpointError` naming
    the checkpoint and ``restart_hint`` (how to start again deliberately) when it cannot be
    read. Nothing of ``run_dir`` is changed when reading fails."""
    from dpm import runner

    path = Path(run_dir) / runner.CHECKPOINT
    try:
        return runner.JetRun.resume(run_dir)
    except DAMAGED as e:
        raise CheckpointError(f"the checkpoint {path} cannot be resumed ({type(e).__name__}: "
                              f"{e}); nothing in {run_dir} was changed. To start this run "
                              f"again from t = 0, replacing it: {restart_hint}") from e


def _dpm_simulate(case: DpmCase, cfg, run_dir, progress=False, restart=False):
    """Run or resume the DPM jet in ``run_dir``; returns (summary, resumed, wall_s).

    A run directory holding a checkpoint is resumed; one whose checkpoint cannot be read, or
    whose ``config.toml`` is another configuration, raises CheckpointError unless ``restart``
    (then the run starts again from t = 0, replacing the directory's run)."""
    from dpm import config as dc
    from dpm import runner

    t0 = time.perf_counter()
    toml = dc.to_toml(cfg)
    if case.engine == "lammps":
        return _lammps_simulate(case, cfg, run_dir, t0)
    hint = (f"rerun the sweep with --restart (e.g. granjet study ... --cases '{case_id(case)}' "
            "--restart)")
    has_run = (run_dir / runner.CHECKPOINT).exists()
    if has_run and not restart:
        cfg_file = run_dir / runner.CONFIG
        if not cfg_file.is_file() or cfg_file.read_text() != toml:
            raise CheckpointError(f"{run_dir} holds a run of another configuration ({cfg_file} "
                                  "differs from the case's): it is neither resumed nor "
                                  f"replaced. To start the case again from t = 0: {hint}")
        if (run_dir / runner.SUMMARY).exists():         # the run had finished
            return json.loads((run_dir / runner.SUMMARY).read_text()), True, 0.0
        r, resumed = resume_run(run_dir, hint), True
    else:
        r, resumed = runner.JetRun.start(cfg, run_dir, overwrite=True), False
    try:
        summary = r.run(progress=progress)
    finally:
        r.close()
    return summary, resumed, time.perf_counter() - t0


def _lammps_simulate(case: DpmCase, cfg, run_dir, t0):
    """The case's jet exported (dpm.lammps) and run in LAMMPS in ``run_dir``, on
    ``case.threads`` MPI ranks (``lmp`` from dpm.lammps.lammps_executable; ``mpirun`` beside
    it or on the PATH); a run that reached its last dump is kept. Returns (summary, resumed,
    wall_s) as _dpm_simulate does."""
    from dpm import config as dc
    from dpm import lammps as dl
    from dpm.io import lammps as lio

    last = run_dir / dl.DUMP_DIR / f"snap_{cfg.total_steps}.txt"
    done = last.is_file() and (run_dir / "config.toml").is_file() and \
        (run_dir / "config.toml").read_text() == dc.to_toml(cfg)
    if not done:
        dl.export_jet(cfg, run_dir)
        dl.run_lammps(run_dir, nprocs=case.threads)
    diag = lio.read_lammps_diagnostics(run_dir)
    summary = {"time": float(diag["time"][-1]), "steps": cfg.total_steps, "engine": "lammps",
               "particles_free": int(diag["present"][-1])}
    return summary, done, time.perf_counter() - t0


def _run_snapshots(run_dir):
    """The snapshot dicts of a run directory, ours (snapshots/) or an exported LAMMPS jet's
    (dump/, read through dpm.io.lammps)."""
    from compare.coarse_grain import load_snapshot, validate_snapshot
    from dpm.io import lammps as lio
    from dpm.io import list_snapshots

    if lio.is_lammps_run(run_dir):
        meta = lio.read_meta(run_dir)
        return [validate_snapshot(lio.read_lammps_snapshot(p, meta))
                for p in lio.list_dumps(run_dir)]
    return [load_snapshot(p) for p in list_snapshots(run_dir)]


def _dpm_coarse_grain(case: DpmCase, cfg, run_dir, attrs):
    """The plate flow of the late snapshots coarse-grained on the plate's depth grid; phi
    from (5.5), falling back to ``case.phi_fallback`` when it cannot be estimated."""
    from compare.coarse_grain import CGGrid, CGParams, reduce_plate_flow

    dd = cfg.species.diameter
    z_cut = case.z_cut_per_d * dd
    t_from = case.average_from * cfg.run.duration
    snaps = [s for s in _run_snapshots(run_dir) if s["time"] >= t_from - 1e-9]
    if not snaps:
        raise ConfigError(f"average_from = {case.average_from!r} leaves no snapshot in "
                          f"{run_dir}")
    (x0, x1), (y0, y1) = cfg.domain.x, cfg.domain.y
    grid = CGGrid.plate(x0, x1, y0, y1, dx=case.cg_dx_per_d * dd)
    params = CGParams(width=case.cg_width_per_d * dd)
    ix, iy = attrs["impingement_x_m"], attrs["impingement_y_m"]
    phi_box = case.phi_box or (ix + 0.02, ix + 0.06, iy - 0.02, iy + 0.02)
    kw = dict(z_cut=z_cut, column_fraction=case.column_fraction,
              base_layer=case.base_layer_per_d * dd, phi_box=phi_box, min_count=case.min_count,
              n_windows=min(case.n_windows, len(snaps)), attrs=attrs)
    phi_source = "auto (5.5)"
    try:
        cg, rule, cvz = reduce_plate_flow(snaps, grid, params, phi=case.phi, **kw)
    except PhiEstimationError as e:
        if case.phi != "auto":
            raise
        phi_source = f"fallback {case.phi_fallback} ({e})"
        cg, rule, cvz = reduce_plate_flow(snaps, grid, params, phi=case.phi_fallback, **kw)
    cg.fields.attrs["phi_source"] = phi_source
    info = {"width_m": params.width, "dx_m": float(grid.x[1] - grid.x[0]), "z_cut_m": z_cut,
            "n_snapshots": len(snaps), "n_windows": len(cg.windows),
            "time_window_s": [float(snaps[0]["time"]), float(snaps[-1]["time"])],
            "min_count_5_13": case.min_count, "phi_box_m": list(phi_box),
            "plate_flow_rule": rule, "base_layer_m": case.base_layer_per_d * dd,
            "column_vz_m_s": cvz}
    return cg, phi_source, info


def _dpm_diagnostics(run_dir, t_from):
    from dpm import runner
    from dpm.io import lammps as lio

    diag = (lio.read_lammps_diagnostics(run_dir) if lio.is_lammps_run(run_dir)
            else runner.read_diagnostics(run_dir))
    if "jet_speed" not in diag:            # LAMMPS runs have no jet probe
        diag["jet_speed"] = np.full(len(diag["time"]), np.nan)
    late = diag["time"] >= t_from - 1e-9
    inflow = float(np.nanmean(diag["inflow_rate"][late])) if late.any() else float("nan")
    jet = diag["jet_speed"][late]
    return inflow, float(np.nanmean(jet)) if np.isfinite(jet).any() else None


def run_dpm_case(case: DpmCase, root, progress: bool = False, restart: bool = False) -> dict:
    """Run (or resume) a DPM jet, coarse-grain its late snapshots, write fields.nc, metrics.json.

    The case's ``run/`` is kept and resumed; with ``restart`` a run that cannot be resumed
    starts again from t = 0 (:func:`_dpm_simulate`)."""
    from compare.coarse_grain import section_flux
    from compare.metrics import regime, shock_metrics, spread
    from dpm import config as dc
    from granjet.fields import write_netcdf

    cfg = case.config()  # validates before any work
    d = case_dir(root, case)
    run_dir = d / "run"
    clear(d, keep=("run",))              # the run is _dpm_simulate's to keep or replace
    d.mkdir(parents=True, exist_ok=True)
    threads = set_threads(case.threads)
    t0 = time.perf_counter()
    summary, resumed, t_run = _dpm_simulate(case, cfg, run_dir, progress, restart)
    ix, iy = (float(v) for v in dc.funnel_geometry(cfg)["impact"][:2])
    attrs = {"case_id": case_id(case), "series": case.series, "preset": case.preset,
             "impingement_x_m": ix, "impingement_y_m": iy}
    cg, phi_source, info = _dpm_coarse_grain(case, cfg, run_dir, attrs)
    fields = cg.fields
    m, s = shock_metrics(fields)
    reg = regime(fields, m)
    wins = [shock_metrics(w)[0] for w in cg.windows]
    write_netcdf(fields, d / "fields.nc")
    inflow, jet = _dpm_diagnostics(run_dir, case.average_from * cfg.run.duration)
    flux = section_flux(fields, "x", particle_mass=float(fields.attrs["particle_mass_kg"]))
    h_err = fields["h_err"].values
    rec = _record(case, m, reg, time.perf_counter() - t0, cfg.funnel.outlet_diameter,
                  spread(wins) if len(wins) >= 2 else None, {
        "summary": s, "error_kind": f"95 % t-interval over {len(wins)} time windows",
        "metrics_windows": [w.to_dict() for w in wins], "run_wall_s": t_run,
        "resumed": resumed, "threads": threads,
        "dpm_summary": {k: summary.get(k) for k in ("time", "steps", "particles_total",
                                                      "particles_free", "particle_steps_per_s",
                                                      "free_particle_steps_per_s", "wall_s")},
        "particle_diameter_m": cfg.species.diameter, "inflow_particles_per_s": inflow,
        "jet_speed_m_s": jet, "phi": float(fields.attrs["phi"]), "phi_source": phi_source,
        "cg": info,
        "h_err_median_pct": float(np.nanmedian(h_err)) if np.isfinite(h_err).any() else None,
        "flux_particles_per_s_max": float(np.nanmax(flux.values))
        if np.isfinite(flux.values).any() else None})
    write_json(rec, d / "metrics.json")
    return rec


def run_case(case, root, after=None, restart: bool = False) -> dict:
    """Run one case (either model) into ``ROOT/cases/<case_id>/``; the Dask task.

    after: ignored; the sweep passes the future of a paired case's DPM partner here, so that
    Dask runs the shallow-flow case only once its partner has finished. restart: a DPM case
    whose checkpoint cannot be resumed starts again from t = 0 (:func:`run_dpm_case`).

    On failure writes ``error.json`` (config, error, traceback) and re-raises: the case stays
    unfinished, is reported as failed, and is retried by the next sweep.
    """
    try:
        if isinstance(case, SweCase):
            return run_swe_case(case, root)
        if isinstance(case, DpmCase):
            return run_dpm_case(case, root, restart=restart)
        raise ConfigError(f"case = {case!r} is not allowed: must be a SweCase or a DpmCase")
    except Exception as exc:             # recorded in error.json, then re-raised
        write_json({"schema": SCHEMA, "status": "failed", "case_id": case_id(case),
                    "model": case.model, "series": case.series, "config": case_config(case),
                    "inclination_deg": case.inclination_deg,
                    "fall_height_m": case.fall_height_m,
                    "error": f"{type(exc).__name__}: {exc}",
                    "traceback": traceback.format_exc()}, case_dir(root, case) / "error.json")
        raise


__all__ = ["run_case", "run_swe_case", "run_dpm_case"]
