"""The thesis's steady jet run by our DPM and reduced to a small folder (the committed one is
``reference/thesis-steady/``).

    granjet thesis-reference [--preset thesis-steady] [--run-dir runs/PRESET]
                             [--out results/PRESET] [--average S] [--dx M] [--restart]
                             [--reduce-only | --interim]
    granjet thesis-reference --out reference/thesis-steady    # regenerate the committed folder
    granjet thesis-reference --preset thesis-29deg --out reference/thesis-29deg

(``python studies/thesis_reference.py`` is the same command.) The default --out is not the
committed folder: writing over it takes naming it.

1. Runs the preset (``thesis-steady`` by default; ``thesis-23deg``, ``thesis-29deg`` and
   ``thesis-hf75`` are the thesis's parameter study, §5.8, ``thesis-kinetic`` its highly
   kinetic case, §5.9) to its end in RUN_DIR, or resumes it there from its last checkpoint
   (the run is long: docs/thesis-reference.md says what it cost); a checkpoint that cannot be
   resumed stops with an error naming it unless --restart. Writers:
   snapshots every 0.01 s (what the coarse-graining reads), diagnostics, energies; the big
   MercuryDPM text files and ParaView files are off.
2. Coarse-grains the last --average seconds (0.5 s; 0.1 s for ``thesis-kinetic``, which is
   not steady: :data:`AVERAGE`) as the thesis did (``granjet compare``: w = 2.5 mm
   on a 1 mm grid, 2 mm for ``thesis-kinetic``'s larger plate (:data:`DX`), phi from (5.5) in
   the thesis's box for the case (:data:`PHI_BOXES`: x 0.10-0.15, y 0.05-0.10 m; for
   ``thesis-hf75`` x > 0.14 m, whose region reaches past x = 0.10 m) or, for
   ``thesis-kinetic``, the thesis's 0.516 (:data:`PHI_VALUES`), time-averaged, the
   cell-count mask (5.13) for the steady-state error maps (5.12), only the flow on the plate),
   with the shock metrics and their spread over independent time windows.
3. Writes OUT (all files together < 5 MB; the folder is replaced as a whole): ``fields.nc``
   (Fields schema, model dpm), ``metrics.json`` (the shock metrics and their spread,
   ``inflow_particles_per_s``, ``phi``, ``stagnation_x_m``, ``h_mean_outside_box_m``,
   ``steady_error``), ``run.json`` (command, commit, simulated and wall seconds, threads, peak
   particle counts), ``diagnostics.csv``, ``inputs.json``, ``config.toml`` and ``top_view.png``;
   with --evolution (by default for ``thesis-kinetic``: :data:`EVOLUTION`) also
   ``evolution.json`` (the metrics and their spread of the --average window ending at each
   given time and at the run's end) and ``evolution.png`` (h and Fr with the Fr = 1 line at
   each of those times).

--reduce-only skips step 1 (the run must be complete). --interim reduces a run still in
progress (or stopped) up to its last checkpoint, without touching it: the folder's run.json then
says ``"complete": false`` and the simulated time reached, so an interim folder is never mistaken
for the finished run. --preset, --set change the run (tests use the ``smoke`` preset).
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import zipfile
from pathlib import Path

import numpy as np

from granjet.atomic import atomic_open
from granjet.errors import CheckpointError, ConfigError, GranjetError
from granjet.provenance import commit as _commit

WRITERS = ["output.data_interval=0", "output.fstat_interval=0", "output.vtk_interval=0",
           "output.ene_interval=0.01", "output.snapshot_interval=0.01"]
MAX_BYTES = 5 * 1024 * 1024
DIAG_STRIDE = 5
PHI_BOXES = {"thesis-hf75": (0.14, 0.25, 0.05, 0.10)}
"""(x0, x1, y0, y1) [m] of the box for the typical volume fraction (5.5) of the presets whose
case the thesis measured elsewhere than in its main box (x 0.10-0.15, y 0.05-0.10 m, granjet
compare's default): at H_f = 75 mm in x > 0.14 m, 0.05 <= y <= 0.10 m (§5.8.2; the region's
lowest point is at x = 0.091 m, so the main box would hold its jump), to the plate's end."""
PHI_VALUES = {"thesis-kinetic": "0.516"}
"""--phi of the presets whose case the thesis reduced with a given volume fraction: the highly
kinetic jet with the main case's 0.516 (§5.9.5; it is not steady, and no box of it is the
dense steady flow (5.5) needs)."""
DX = {"thesis-kinetic": 0.002}
"""--dx [m] of the presets whose plate is larger than the main case's: the kinetic case's
0.60 x 0.25 m plate at 1 mm is 150,000 cells, whose fields alone exceed the folder's 5 MB
(``--interim --average 0.1``: 7.1 MB at t = 0.5 s; 5.2 MB at t = 0.68 s on 70,000 cells of
it); at 2 mm 2.7 MB at t = 0.68 s, and 2 mm is still finer than the kernel's w = 2.5 mm. The
thesis kept 1 mm on a smaller domain (§5.9.5), which --extent gives where the region's size
is known: the jump strength (``jump_gradient``) grows as the cells shrink, so it compares
with the thesis's 350 mm/m only at 1 mm."""
AVERAGE = {"thesis-kinetic": 0.1}
"""--average [s] of the presets whose flow the thesis found not steady: the kinetic jet's
fields are the thesis's at one time, t = 2.97 s (§5.9.2: "time averaging of results is thus
not allowed"), so its reduction averages the last 0.1 s (10 snapshots), whose 4 windows'
spread holds that span's drift, instead of the steady cases' 0.5 s."""
EVOLUTION = {"thesis-kinetic": (0.5, 1.0, 1.5, 2.0, 2.5)}
"""--evolution [s] of the presets whose flow the thesis found not steady: the times at which
the reduction also measures the region, each from the --average window ending there, beside
the run's end (the thesis's fig. 5.18 shows the kinetic jet's plate every 0.5 s)."""


def run_config(preset: str, overrides: list[str]):
    """The run's configuration: the preset with :data:`WRITERS` and ``overrides``."""
    from dpm import load_config

    return load_config(preset=preset, overrides=WRITERS + list(overrides))


def check_plate_box(box, cfg, option: str) -> None:
    """Refuse, before the run, a box given to `option` (--phi-box, --extent) that is not a box
    inside the run's plate (the reduction would fail only after hours of running)."""
    (px0, px1), (py0, py1) = cfg.domain.x, cfg.domain.y
    x0, x1, y0, y1 = box
    if not (all(map(math.isfinite, box)) and px0 <= x0 < x1 <= px1 and py0 <= y0 < y1 <= py1):
        raise ConfigError(f"{option} = {list(box)} m is not allowed: needs X0 < X1 within the "
                          f"plate's x [{px0:g}, {px1:g}] m and Y0 < Y1 within its y "
                          f"[{py0:g}, {py1:g}] m")


def check_evolution(times, average: float, end: float) -> None:
    """Refuse an --evolution time outside (average, end) [s]: its window must start after t = 0
    and end before the run's end (`end`: the configured duration, before the run)."""
    for t in times:
        if not average < t < end:
            raise ConfigError(f"evolution = {t!r} s is not allowed: each time must be in "
                              f"({average:g}, {end:g}) s (after the first --average window, "
                              "before the run's end)")


def run_to_end(run_dir: Path, preset: str, overrides: list[str], restart: bool = False) -> dict:
    """Start the run in run_dir, or resume it from its checkpoint; returns its summary.

    A checkpoint that cannot be resumed raises CheckpointError (nothing changed) unless
    ``restart``: then the run starts again from t = 0 in run_dir."""
    from dpm.runner import CHECKPOINT, SUMMARY, run_jet
    from studies.runners import resume_run

    if (run_dir / SUMMARY).is_file():
        return json.loads((run_dir / SUMMARY).read_text())
    cfg = run_config(preset, overrides)
    if (run_dir / CHECKPOINT).is_file():
        try:
            r = resume_run(run_dir, "rerun with --restart (granjet thesis-reference ... "
                                    "--restart)")
        except CheckpointError:
            if not restart:
                raise
        else:
            try:
                return r.run()
            finally:
                r.close()
    return run_jet(cfg, run_dir, overwrite=True)


def _steady_error(fields) -> float:
    """Median over the cells with data of the steady-state error of h (thesis 5.12)."""
    if "h_err" not in fields:
        return float("nan")
    e = np.asarray(fields["h_err"].values, float)
    e = e[np.isfinite(e)]
    return float(np.median(e)) if e.size else float("nan")


def checkpoint_summary(run_dir: Path) -> dict:
    """What a run in progress has done by its last checkpoint, read from the checkpoint file
    alone (resuming would truncate the live run's files to the checkpoint)."""
    from dpm.runner import CHECKPOINT
    path = run_dir / CHECKPOINT
    if not path.is_file():
        raise ConfigError(f"run-dir = {str(run_dir)!r} holds no checkpoint ({CHECKPOINT}) to "
                          "reduce")
    try:
        with np.load(path, allow_pickle=False) as z:
            state = json.loads(str(z["run_state"]))
            dt, t = float(z["sim.scalars"][0]), float(z["sim.scalars"][2])
            n_fixed = int(z["jet.n_fixed"])
            counters = json.loads(str(z["jet.counters"]))
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as e:
        raise CheckpointError(f"the checkpoint {path} cannot be read ({type(e).__name__}: {e}): "
                              "no interim reduction of it") from e
    from dpm.runner import read_run_log

    wall = max(state["wall"], 1e-12)
    log = read_run_log(run_dir, until=t)
    return dict(time=t, steps=int(round(t / dt)), wall_s=state["wall"],
                threads=log[-1]["threads"] if log else None,
                particles_fixed=n_fixed, counters=counters,
                particle_steps_per_s=state["particle_steps"] / wall,
                free_particle_steps_per_s=state["free_particle_steps"] / wall)


def reduce_run(run_dir: Path, out: Path, average: float, windows: int = 4,
               phi: str = "auto", command: str = "", interim: bool = False,
               phi_box: tuple | None = None, dx: float = 0.001,
               extent: tuple | None = None, evolution: tuple = ()) -> dict:
    """Coarse-grain and measure the run's last `average` seconds into the folder `out`
    (with `interim`, the seconds before the last checkpoint of a run not yet finished); phi
    'auto' is (5.5) averaged over `phi_box` = (x0, x1, y0, y1) [m] (None: granjet compare's
    default, the thesis's main box); dx [m] the grid's spacing, extent (x0, x1, y0, y1) [m] its
    domain (None: the run's box); `evolution` [s]: also the `average` windows ending at these
    times (each in (average, end); an interim reduction skips those past its end)."""
    from compare.cli import main as compare_main
    from dpm.runner import CONFIG, DIAGNOSTICS, INPUTS, SUMMARY, read_diagnostics, read_run_log
    from granjet.fields import read_fields

    summary_path = run_dir / SUMMARY
    complete = summary_path.is_file()
    if complete:
        summary = json.loads(summary_path.read_text())
    elif interim:
        summary = checkpoint_summary(run_dir)
    else:
        raise ConfigError(f"run-dir = {str(run_dir)!r} holds no finished run ({SUMMARY} missing):"
                          " run it to the end first (without --reduce-only), or reduce it as it "
                          "stands with --interim")
    t_end = float(summary["time"])
    if not 0.0 < average < t_end:
        raise ConfigError(f"average = {average!r} s is outside the allowed range (0, {t_end:g}) s"
                          " (the run's length)")
    check_evolution(evolution, average, math.inf if interim else t_end)
    evolution = tuple(float(t) for t in evolution if t < t_end)
    work = out.with_name(out.name + ".tmp")
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)

    def coarse_grain(dst: Path, t1: float):
        """granjet compare of the `average` seconds up to t1 into dst: its metrics.json and
        Fields."""
        rc = compare_main([str(run_dir), "--out", str(dst), "--phi", phi,
                           *(["--phi-box", *(repr(float(v)) for v in phi_box)] if phi_box
                             else []),
                           "--t-start", repr(t1 - average), "--t-end", repr(t1),
                           "--dx", repr(float(dx)),
                           *(["--extent", *(repr(float(v)) for v in extent)] if extent else []),
                           "--windows", str(windows), "--single"])
        if rc != 0:                 # compare has printed what was wrong; nothing is replaced
            shutil.rmtree(work, ignore_errors=True)
            raise GranjetError(f"the reduction of {run_dir} stopped: its coarse-graining "
                               f"(granjet compare) exited with status {rc}; {out} is unchanged")
        return json.loads((dst / "metrics.json").read_text()), read_fields(dst / "dpm_fields.nc")

    cg, fields = coarse_grain(work / "cg", t_end)
    evo = [(t, *coarse_grain(work / f"evo-{k}", t)) for k, t in enumerate(evolution)]
    shutil.move(work / "cg" / "dpm_fields.nc", work / "fields.nc")
    shutil.move(work / "cg" / "top_views.png", work / "top_view.png")
    diag = read_diagnostics(run_dir)
    t = diag["time"]
    window = (t >= t_end - average) & (t <= t_end)
    rate = diag["outlet_rate"][window]
    m = cg["dpm"]
    metrics = dict(m, inflow_particles_per_s=float(np.nanmean(rate)),
                   inflow_particles_per_s_std=float(np.nanstd(rate)),
                   phi=float(cg["dpm_cg"]["phi"]), stagnation_x_m=m["stagnation_x_m"],
                   h_mean_outside_box_m=m["h_mean_box_m"], steady_error=_steady_error(fields),
                   spread=cg.get("dpm_spread"), windows=cg.get("dpm_windows"),
                   coarse_graining=cg["dpm_cg"], averaged_s=[t_end - average, t_end])
    with atomic_open(work / "metrics.json") as f:
        json.dump(metrics, f, indent=1, default=float)
    present = diag["present"][t <= t_end + 1e-12]
    run = dict(command=command, commit=_commit(), complete=complete,
               run_dir=str(run_dir), simulated_s=t_end, wall_s=summary["wall_s"],
               threads=summary.get("threads"), steps=summary["steps"],
               peak_free_particles=int(np.nanmax(present)) if present.size else 0,
               fixed_particles=summary["particles_fixed"],
               peak_particles=int(np.nanmax(present)) + int(summary["particles_fixed"]),
               counters=summary["counters"],
               particle_steps_per_s=summary["particle_steps_per_s"],
               free_particle_steps_per_s=summary["free_particle_steps_per_s"])
    log = read_run_log(run_dir, until=t_end)
    if log:   # the code each start and resume ran (run.json's commit is this reduction's)
        run["run_log"] = log
    with atomic_open(work / "run.json") as f:
        json.dump(run, f, indent=1)
    for name in (CONFIG, INPUTS):
        if (run_dir / name).is_file():
            shutil.copy(run_dir / name, work / name)
    # the diagnostics up to t_end (a live run appends beyond its checkpoint), every
    # DIAG_STRIDE-th row and the last: cumulative counters and window means (what
    # swe.jet.from_dpm reads) are unchanged by the thinning, and 3 s of rows stay < 0.2 MB
    lines = (run_dir / DIAGNOSTICS).read_text().splitlines(keepends=True)
    rows = [ln for ln in lines[1:] if float(ln.split(",", 1)[0]) <= t_end + 1e-12]
    keep = rows[::DIAG_STRIDE] + ([rows[-1]] if rows and (len(rows) - 1) % DIAG_STRIDE else [])
    with atomic_open(work / DIAGNOSTICS) as f:
        f.write(lines[0])
        f.writelines(keep)
    if evo:
        evo.append((t_end, cg, fields))
        _write_evolution(work, evo, average)
    for d in [work / "cg", *work.glob("evo-*")]:
        shutil.rmtree(d)
    size = sum(p.stat().st_size for p in work.iterdir())
    if size > MAX_BYTES:
        raise RuntimeError(f"reference folder would hold {size / 2**20:.1f} MB (limit 5 MB): "
                           "coarsen the grid (--dx) or thin diagnostics")
    if out.exists():
        shutil.rmtree(out)
    work.rename(out)
    return metrics


def _write_evolution(work: Path, evo, average: float) -> None:
    """evolution.json and evolution.png of [(t_end [s], compare's metrics.json, Fields)]."""
    from types import SimpleNamespace

    from compare.plots import top_views

    rec = {"average_s": average,
           "times": [{"t_end_s": t, "averaged_s": [t - average, t], "metrics": c["dpm"],
                      "spread": c.get("dpm_spread")} for t, c, _ in evo]}
    with atomic_open(work / "evolution.json") as f:
        json.dump(rec, f, indent=1, default=float)
    # the markers of compare's top views, None (not found) as nan
    marks = [SimpleNamespace(**{k: (math.nan if v is None else v) for k, v in c["dpm"].items()})
             for _, c, _ in evo]
    top_views([f for _, _, f in evo], work / "evolution.png", metrics=marks, dpi=60,
              labels=[f"t = {t - average:.2f}-{t:.2f} s, {c['dpm']['shape']}"
                      for t, c, _ in evo])


EXAMPLES = """examples:
  granjet thesis-reference                          # run or resume, then reduce -> results/
  granjet thesis-reference --interim --average 0.2 --out results/thesis-interim
  granjet thesis-reference --out reference/thesis-steady   # regenerate the committed folder
  granjet thesis-reference --preset smoke --run-dir runs/smoke --out results/smoke-ref"""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granjet thesis-reference", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=EXAMPLES)
    ap.add_argument("--run-dir", type=Path, default=None,
                    help="the DPM run directory (default runs/PRESET)")
    ap.add_argument("--out", type=Path, default=None,
                    help="the reduced folder, replaced as a whole (default results/PRESET; the "
                         "committed ones are reference/PRESET)")
    ap.add_argument("--average", type=float, default=None,
                    help="average over the run's last AVERAGE seconds (default 0.5; for "
                         "thesis-kinetic, which is not steady, 0.1)")
    ap.add_argument("--windows", type=int, default=4,
                    help="independent time windows for the metrics' error bars "
                         "(default %(default)s)")
    ap.add_argument("--phi", default=None,
                    help="typical volume fraction, or 'auto': (5.5) in --phi-box (default "
                         "auto; for thesis-kinetic 0.516, the thesis's value for that case)")
    ap.add_argument("--dx", type=float, default=None,
                    help="grid spacing of the coarse-grained fields [m] (default 0.001; for "
                         "thesis-kinetic, whose plate is 0.60 x 0.25 m, 0.002)")
    ap.add_argument("--extent", type=float, nargs=4, metavar=("X0", "X1", "Y0", "Y1"),
                    default=None,
                    help="domain of the coarse-grained fields [m], inside the plate (default "
                         "the whole plate)")
    ap.add_argument("--phi-box", type=float, nargs=4, metavar=("X0", "X1", "Y0", "Y1"),
                    default=None,
                    help="box for phi 'auto' [m] (default the thesis's box for the case: "
                         "x 0.10-0.15, y 0.05-0.10; for thesis-hf75 x 0.14-0.25, y 0.05-0.10)")
    ap.add_argument("--evolution", type=float, nargs="*", metavar="T", default=None,
                    help="also measure the --average window ending at each time T [s] into "
                         "evolution.json and evolution.png (default none; for thesis-kinetic, "
                         "which is not steady, 0.5 1.0 1.5 2.0 2.5; --evolution alone: none)")
    ap.add_argument("--preset", default="thesis-steady",
                    help="the DPM preset of the run (default %(default)s)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a configuration key of the run (repeatable; default none)")
    ap.add_argument("--restart", action="store_true",
                    help="start the run again from t = 0 if its checkpoint cannot be resumed "
                         "(default: stop with an error naming the file; nothing is deleted)")
    ap.add_argument("--reduce-only", action="store_true",
                    help="only reduce a finished run (default: run or resume it first)")
    ap.add_argument("--interim", action="store_true",
                    help="reduce the run as it stands at its last checkpoint, without touching "
                         "it (implies --reduce-only); run.json says complete: false")
    return ap


def with_defaults(args):
    """The parsed arguments with --run-dir and --out defaulted from --preset: runs/PRESET and
    results/PRESET (never the committed reference/ folder)."""
    args.run_dir = args.run_dir or Path("runs") / args.preset
    args.out = args.out or Path("results") / args.preset
    args.phi_box = tuple(args.phi_box) if args.phi_box else PHI_BOXES.get(args.preset)
    args.phi = args.phi or PHI_VALUES.get(args.preset, "auto")
    args.dx = DX.get(args.preset, 0.001) if args.dx is None else args.dx
    args.average = AVERAGE.get(args.preset, 0.5) if args.average is None else args.average
    args.extent = tuple(args.extent) if args.extent else None
    args.evolution = (EVOLUTION.get(args.preset, ()) if args.evolution is None
                      else tuple(args.evolution))
    return args


def main(argv=None) -> int:
    ap = build_parser()
    args = with_defaults(ap.parse_args(argv))
    if not (math.isfinite(args.average) and args.average > 0):
        ap.error(f"--average = {args.average} is not allowed: must be > 0 s")
    if not (math.isfinite(args.dx) and 0 < args.dx <= 0.01):
        ap.error(f"--dx = {args.dx} is not allowed: must be in (0, 0.01] m")
    try:
        cfg = run_config(args.preset, args.set)
        for option, box in (("phi-box", args.phi_box), ("extent", args.extent)):
            if box is not None:
                check_plate_box(box, cfg, option)
        check_evolution(args.evolution, args.average, cfg.run.duration)
        if not (args.reduce_only or args.interim):
            run_to_end(args.run_dir, args.preset, args.set, restart=args.restart)
        command = " ".join([ap.prog] + list(sys.argv[1:] if argv is None else argv))
        m = reduce_run(args.run_dir, args.out, args.average, args.windows, args.phi, command,
                       interim=args.interim, phi_box=args.phi_box, dx=args.dx,
                       extent=args.extent, evolution=args.evolution)
    except CheckpointError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except GranjetError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}: phi {m['phi']:.3f}, inflow {m['inflow_particles_per_s']:.0f} "
          f"particles/s, stagnation x {m['stagnation_x_m']}, length {m['length_m']} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
