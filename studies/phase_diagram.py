"""Phase-diagram sweep of the granular jet over inclination zeta and fall height H_f, both
models, on dask.distributed; then the side-by-side report (studies/report.py).

    granjet study [--preset default|thesis|tiny] [--out results/default]
        [--models swe dpm] [--cases PATTERN ...] [--scheduler ADDRESS] [--workers N]
        [--restart] [--amdahl] [--no-report] [--list]

(``python studies/phase_diagram.py`` is the same command.)

Each case (studies/cases.py) runs as one task: a LocalCluster of processes, one single-threaded
worker per core (numba threads 1), unless --scheduler names a running scheduler. Each finished
case is written atomically under OUT/cases/<case_id>/ (fields.nc, metrics.json); a rerun skips
finished cases and redoes broken ones; an unfinished DPM case resumes from its checkpoint, and
one whose checkpoint cannot be resumed stops with an error unless --restart. Then
OUT/metrics.nc gathers the metrics over (series, inclination_deg, fall_height_m,
nozzle_diameter_m) and OUT/report/report.html is built.

Presets:
  default  shallow flow on a 7 x 6 (zeta, H_f) grid, zeta 23-29 deg, H_f 50-75 mm, 2 mm cells,
           on the thesis plate lengthened to 0.45 m; DPM at the `quick` scale for the points
           in DEFAULT_DPM_POINTS (26.7 and 23 deg at 50 mm), each with a shallow-flow partner
           on the DPM's plate and grid matched to its jet (swe.jet.from_dpm of the DPM run:
           measured flux, impact speed, jet radius, phi), run after it.
  thesis   the full study: zeta 23-29 deg every 0.5 deg x H_f 50-75 mm every 5 mm, 1 mm cells,
           D = 15 mm; DPM at the thesis scale (preset thesis-steady: its 3 s took 9,822 s
           on 2 threads of a 2-core machine, docs/thesis-reference.md; a single-threaded
           worker is 1.5-1.8x slower, the jet's measured 2-thread speed-up at t = 3 s) at the
           thesis's points (23, 26.7, 29 deg at 50 mm; 26.7 deg at 75 mm).
  tiny     two coarse shallow-flow cases (the tests; seconds).
"""
from __future__ import annotations

import argparse
import fnmatch
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

# Light imports only: every spawned Dask worker re-imports this module before it can start
# (compare, dpm and swe are imported by the tasks that need them).
from granjet.errors import ConfigError
from studies import cases as C
from studies import store as S
from studies.headline import REFERENCE_DIR, thesis_references

ROOT = Path(__file__).resolve().parent.parent

DEFAULT_ZETAS = (23.0, 24.0, 25.0, 26.0, 26.7, 28.0, 29.0)
DEFAULT_HFS = (0.05, 0.055, 0.06, 0.065, 0.07, 0.075)
DEFAULT_DPM_POINTS = ((26.7, 0.05), (23.0, 0.05))
"""(zeta [deg], H_f [m]) of the default sweep's DPM quick runs: the thesis's reference case and
its shallowest inclination. A quick run is about 2 minutes of one core (0.8 s simulated,
~12,000 free particles at the end; docs/config.md), so the default sweep affords two beside the
shallow-flow grid; add points with --dpm-points."""
THESIS_ZETAS = tuple(23.0 + 0.5 * k for k in range(13))
THESIS_HFS = (0.05, 0.055, 0.06, 0.065, 0.07, 0.075)
THESIS_DPM_POINTS = ((23.0, 0.05), (26.7, 0.05), (29.0, 0.05), (26.7, 0.075))


@dataclass(frozen=True)
class Study:
    """A named sweep: its cases in submission order (longest first)."""
    name: str
    cases: tuple = field(default_factory=tuple)
    description: str = ""


def make_study(preset: str = "default", *, zetas=None, hfs=None, dpm_points=None,
               cell_size_m=None, t_end=None, nozzle_diameters=None,
               friction="default") -> Study:
    """The cases of a preset, with optional replacements of its axes and resolution.

    zetas [deg], hfs [m], nozzle_diameters [m]: the shallow-flow grid; dpm_points: (zeta, H_f)
    pairs for DPM cases (each with its shallow-flow partner on the DPM plate); cell_size_m [m]
    and t_end [s]: shallow-flow resolution and longest simulated time; friction: every
    shallow-flow case's basal friction (studies.cases.SweCase: "default" is the law
    calibrated from our DPM chute flows, "illustrative" the hand-picked set).
    """
    if preset == "default":
        zs, hs, dp, dpm_preset, cs, te = DEFAULT_ZETAS, DEFAULT_HFS, DEFAULT_DPM_POINTS, \
            "quick", 2e-3, 10.0        # 23-24 deg jets are steady only after ~8 s
        swe_kw, Ds = {}, (0.015,)
    elif preset == "thesis":
        zs, hs, dp, dpm_preset, cs, te = THESIS_ZETAS, THESIS_HFS, THESIS_DPM_POINTS, \
            "thesis-steady", 1e-3, 12.0
        swe_kw, Ds = {}, (0.015,)
    elif preset == "tiny":
        zs, hs, dp, dpm_preset, cs, te = (24.0, 28.0), (0.05,), (), "smoke", 6e-3, 0.6
        swe_kw, Ds = {"x_range": (-0.021, 0.15), "y_range": (0.0, 0.09),
                      "steady_interval": 0.05}, (0.015,)
    else:
        raise ConfigError(f"preset = {preset!r} must be one of default, thesis, tiny")
    zs = tuple(zetas) if zetas else zs
    hs = tuple(hfs) if hfs else hs
    dp = tuple(dpm_points) if dpm_points is not None else dp
    cs = cell_size_m or cs
    te = t_end or te
    Ds = tuple(nozzle_diameters) if nozzle_diameters else Ds
    out = []
    for z, hf in dp:  # DPM first: the longest tasks start first
        dc = C.DpmCase(float(z), float(hf), preset=dpm_preset,
                       overrides=C.DpmCase.__dataclass_fields__["overrides"].default
                       + ("run.threads=1",))
        out.append(dc)
        out.append(C.companion_swe(dc, t_end=te, friction=friction))
    if preset == "default":
        # the headline and the thesis-scale column: shallow flow with each committed
        # thesis-scale DPM reference's own jet (thesis-steady first)
        for ref in sorted(thesis_references(), key=lambda r: r["dir"] != REFERENCE_DIR):
            out.append(C.SweCase(ref["inclination_deg"], ref["fall_height_m"],
                                 nozzle_diameter_m=ref["nozzle_diameter_m"], cell_size_m=1e-3,
                                 t_end=te, series="swe_thesis", convergence=True,
                                 matched_to=str(ref["dir"]), friction=friction))
    for D in Ds:
        for z in zs:
            for hf in hs:
                out.append(C.SweCase(float(z), float(hf), nozzle_diameter_m=float(D),
                                     cell_size_m=cs, t_end=te, friction=friction, **swe_kw))
    return Study(preset, tuple(out), __doc__)


def select(cases, models=None, patterns=None):
    """Cases whose model is in ``models`` ("swe", "dpm"; a DPM case's shallow-flow partner
    counts as swe) and whose case_id matches one of the glob ``patterns``."""
    sel = [c for c in cases if not models or c.model in models]
    if patterns:
        sel = [c for c in sel if any(fnmatch.fnmatch(C.case_id(c), p) or p == C.case_id(c)
                                     for p in patterns)]
    return sel


def _runnable(sel, all_cases, out):
    """The selection less the shallow-flow partners whose DPM case is neither selected nor
    finished in ``out`` (``--models swe`` on a fresh directory): they are said, not failed."""
    ids = {C.case_id(c) for c in sel}
    by_id = {C.case_id(c): c for c in all_cases}
    keep, skip = [], []
    for c in sel:
        pid = C.partner_id(c) if isinstance(c, C.SweCase) else None
        if pid is None or pid in ids or (pid in by_id and S.case_status(out, by_id[pid]) == "done"):
            keep.append(c)
        else:
            skip.append(C.case_id(c))
    if skip:
        print(f"skipping {len(skip)} shallow-flow partner(s) whose DPM case is not selected and "
              f"not finished in {out}: {', '.join(skip)}")
    return keep


def _submit(client, run_case, todo, root, restart=False) -> dict:
    """Submit the cases; returns {future: case_id}. A shallow-flow case matched to a DPM case
    of this submission (``SweCase.matched_to = "dpm-case:<id>"``) gets that case's future as
    an argument, so Dask runs it after its partner (and fails it if the partner fails); a
    partner finished earlier is read from disk."""
    by_id, futs = {}, {}
    # partners first, so that their futures exist when a paired case is submitted
    for c in sorted(todo, key=lambda c: c.model != "dpm"):
        cid = C.case_id(c)
        after = by_id.get(C.partner_id(c)) if c.model == "swe" else None
        by_id[cid] = client.submit(run_case, c, root, after, restart, key=f"case-{cid}",
                                   pure=False)
        futs[by_id[cid]] = cid
    return futs


def run_sweep(cases, out, *, scheduler=None, workers=None, progress=True, log=print,
              restart=False) -> dict:
    """Run the unfinished ``cases`` into ``out``; returns {"done", "skipped", "failed", "wall_s"}.

    Finished cases (studies.cases.case_status == "done") are skipped; broken ones are redone.
    ``restart``: a DPM case whose checkpoint cannot be resumed starts again from t = 0
    (studies.runners.run_dpm_case); without it that case fails with the reason.
    """
    from dask.distributed import as_completed
    from tqdm.auto import tqdm

    from studies.cluster import start_client
    from studies.runners import run_case

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    status = {C.case_id(c): S.case_status(out, c) for c in cases}
    todo = [c for c in cases if status[C.case_id(c)] != "done"]
    skipped = [k for k, s in status.items() if s == "done"]
    broken = [k for k, s in status.items() if s == "broken"]
    log(f"{len(cases)} cases: {len(skipped)} finished (skipped), {len(broken)} broken (redo), "
        f"{len(todo) - len(broken)} new")
    done, failed = [], {}
    if todo:
        client, cluster = start_client(scheduler, workers)
        try:
            nw = len(client.scheduler_info()["workers"])
            log(f"dask: {client.scheduler.address}, {nw} workers")
            futs = _submit(client, run_case, todo, str(out.resolve()), restart)
            bar = tqdm(total=len(cases), initial=len(skipped), unit="case", desc="sweep",
                       disable=not progress, dynamic_ncols=True)
            try:
                for fut in as_completed(futs):
                    cid = futs[fut]
                    if fut.status == "error":
                        exc = fut.exception()
                        failed[cid] = f"{type(exc).__name__}: {exc}"
                        bar.write(f"FAILED {cid}: {failed[cid]} (see cases/{cid}/error.json)")
                    else:
                        rec = fut.result()
                        done.append(cid)
                        bar.set_postfix_str(f"{cid[:40]} {rec['regime']} {rec['wall_s']:.0f}s")
                    bar.update(1)
            finally:
                bar.close()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    wall = time.perf_counter() - t0
    return {"done": done, "skipped": skipped, "broken": broken, "failed": failed, "wall_s": wall}


EXAMPLES = """examples:
  granjet study                                   # the default sweep -> results/default/
  granjet study --models swe --friction illustrative --out results/swe-illustrative
  granjet study --zeta 25 27 --hf 0.05 --dpm-points 27,0.05 --out results/mine
  granjet study --list                            # the cases and whether each is finished"""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granjet study", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=EXAMPLES)
    ap.add_argument("--preset", default="default", choices=("default", "thesis", "tiny"),
                    help="the sweep (above; default %(default)s)")
    ap.add_argument("--out", type=Path, default=None,
                    help="results directory (default: results/PRESET)")
    ap.add_argument("--models", nargs="+", choices=("swe", "dpm"), default=None,
                    help="run only these models (default: both)")
    ap.add_argument("--cases", nargs="+", default=None, metavar="PATTERN",
                    help="run only cases whose id matches a glob, e.g. 'swe_zeta26.70_*' "
                         "(default: all; --list shows the ids)")
    ap.add_argument("--zeta", type=float, nargs="+", metavar="DEG",
                    help="replace the inclinations [deg] (default: the preset's)")
    ap.add_argument("--hf", type=float, nargs="+", metavar="M",
                    help="replace the fall heights [m] (default: the preset's)")
    ap.add_argument("--diameters", type=float, nargs="+", metavar="M",
                    help="nozzle diameters D [m] (default: 0.015)")
    ap.add_argument("--dpm-points", nargs="*", metavar="ZETA,HF",
                    help="replace the DPM points, e.g. 26.7,0.05 29,0.05; given with no value: "
                         "no DPM case (default: the preset's)")
    ap.add_argument("--cell-size", type=float, metavar="M",
                    help="shallow-flow grid spacing [m] (default: the preset's)")
    ap.add_argument("--t-end", type=float, metavar="S",
                    help="shallow-flow longest simulated time [s] (default: the preset's)")
    ap.add_argument("--scheduler", help="address of a running dask scheduler, e.g. "
                                        "tcp://host:8786 (default: a LocalCluster here)")
    ap.add_argument("--workers", type=int, help="LocalCluster worker processes, one thread "
                                                "each (default: one per core)")
    ap.add_argument("--restart", action="store_true",
                    help="start again from t = 0 every unfinished DPM case whose checkpoint "
                         "cannot be resumed (damaged, or of another configuration), replacing "
                         "its run/ (default: such a case stops with an error naming the file, "
                         "and nothing is deleted)")
    ap.add_argument("--amdahl", action="store_true",
                    help="also run benchmarks/amdahl.py --json OUT/amdahl.json for the report "
                         "(needs the source tree; default: off)")
    ap.add_argument("--no-report", action="store_true",
                    help="skip building the report (default: build OUT/report/report.html)")
    ap.add_argument("--no-progress", action="store_true",
                    help="no progress bar (default: a bar over the cases)")
    ap.add_argument("--friction", default="default",
                    help="shallow-flow basal friction: 'closure' (calibrated from our DPM chute "
                         "flows, docs/closure.md), 'illustrative' (the hand-picked set), another "
                         "name of swe.jet.FRICTION_LAWS, or 'default' (the calibrated law) "
                         "(default %(default)s)")
    ap.add_argument("--list", action="store_true",
                    help="list the selected cases and whether each is finished, and exit")
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    try:
        pts = None
        if a.dpm_points is not None:
            pts = [tuple(float(v) for v in p.split(",")) for p in a.dpm_points]
            if any(len(p) != 2 for p in pts):
                raise ConfigError(f"--dpm-points {a.dpm_points!r}: each must be ZETA,HF")
        study = make_study(a.preset, zetas=a.zeta, hfs=a.hf, dpm_points=pts,
                           cell_size_m=a.cell_size, t_end=a.t_end, nozzle_diameters=a.diameters,
                           friction=a.friction)
        cases = select(study.cases, a.models, a.cases)
    except (ConfigError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = a.out or Path("results") / a.preset
    if a.list:
        for c in cases:
            print(C.case_id(c), S.case_status(out, c))
        return 0
    if (a.preset == "default" and not (REFERENCE_DIR / "fields.nc").is_file()
            and (not a.models or "swe" in a.models)):
        print(f"note: no {REFERENCE_DIR / 'fields.nc'} (the thesis-scale reference of the "
              "source tree): the headline's matched shallow-flow case is left out; run from a "
              "clone of the repository to include it")
    cases = _runnable(cases, study.cases, out)
    if not cases:
        print("error: no case selected", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    res = run_sweep(cases, out, scheduler=a.scheduler, workers=a.workers,
                    progress=not a.no_progress, restart=a.restart)
    # the study's whole case list (not just this selection) goes into the Dataset
    from studies import gather as G

    ds = G.gather(out, study.cases)
    G.write_dataset(ds, out / "metrics.nc")
    sweep = {"preset": a.preset, "argv": sys.argv[1:] if argv is None else list(argv),
             "n_cases": len(cases), "done": res["done"], "skipped": res["skipped"],
             "broken_redone": res["broken"], "failed": res["failed"],
             "sweep_wall_s": res["wall_s"], "scheduler": a.scheduler or "LocalCluster",
             "workers": a.workers or os.cpu_count(), "finished_at": time.strftime("%F %T"),
             "case_ids": [C.case_id(c) for c in study.cases]}
    if a.amdahl:
        amdahl = ROOT / "benchmarks" / "amdahl.py"
        if not amdahl.is_file():
            print(f"--amdahl: no {amdahl} (the benchmarks are scripts of the source tree): the "
                  "report has no Amdahl table", file=sys.stderr)
        else:
            print("running benchmarks/amdahl.py ...", flush=True)
            rc = subprocess.run([sys.executable, str(amdahl), "--json",
                                 str(out / "amdahl.json")], check=False).returncode
            if rc != 0:
                print(f"--amdahl: benchmarks/amdahl.py failed (exit {rc}): the report has no "
                      "Amdahl table", file=sys.stderr)
    S.write_json(sweep, out / "sweep.json")
    print(f"sweep: {len(res['done'])} run, {len(res['skipped'])} skipped, "
          f"{len(res['failed'])} failed in {res['wall_s']:.1f} s; metrics -> {out / 'metrics.nc'}")
    if not a.no_report:
        from studies.report import build_report
        html = build_report(out)
        print(f"report -> {html}")
    print(f"total wall time {time.perf_counter() - t0:.1f} s")
    return 1 if res["failed"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
