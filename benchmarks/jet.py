#!/usr/bin/env python3
"""The thesis's jet (preset thesis-steady, d = 0.6 mm) over a short window with the jet on the
plate: throughput and where the time goes.

    python benchmarks/jet.py [--threads T] [--start 0.15] [--events 40] [--repeat N]
    python benchmarks/jet.py --from-run RUN_DIR [--threads T] [--events 4]

The state at t = --start s (the falling jet has reached the plate at ~0.1 s) is made once by
running the preset with its writers off and cached in ``~/.cache/granjet-bench/``
(``GRANJET_BENCH_DIR``); every measurement resumes a copy of it and runs --events boundary
events (25 steps each) with the preset's writers and one checkpoint at the end, as a real run
does. Prints

    granjet_jet preset=thesis-steady t0=... steps=S threads=T free=NF fixed=NX
        free_particle_steps_per_s=F all_particle_steps_per_s=A

(``run=RUN_DIR`` in place of the preset with --from-run) and the per-phase profile in the
style of benchmarks/amdahl.py: forces, neighbour lists (the serial part of a rebuild beside
it), integration, insertion/removal events, writers, checkpoints, and the rest (Python
between kernels). --repeat keeps the fastest window.

--from-run takes the state from a run directory's last checkpoint instead (a long run's own
state, e.g. the thesis run at t = 2.5 s, 2.7e5 free particles): the window runs on a copy
(without its snapshots), so the run itself is never touched.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

from machine import machine_line  # benchmarks/, this script's own folder

from dpm import config as C
from dpm.runner import JetRun

PRESET = "thesis-steady"
QUIET = [f"output.{k}_interval=0" for k in ("data", "fstat", "ene", "snapshot", "vtk")]


def cache_dir() -> Path:
    return Path(os.environ.get("GRANJET_BENCH_DIR", Path.home() / ".cache" / "granjet-bench"))


def warm_state(start: float, preset: str = PRESET, quiet=tuple(QUIET)) -> Path:
    """A run directory holding the preset's state at t = start (built once, then cached),
    its writers off (``quiet``: config overrides)."""
    d = cache_dir() / f"jet_{preset}_t{start:g}"
    if (d / "checkpoint.npz").is_file() and (d / "READY").is_file():
        return d
    cfg = C.load_config(preset=preset, overrides=list(quiet) + [
        f"run.duration={start!r}", "checkpoint.interval=0", "checkpoint.wall_interval=0"])
    print(f"building the warm state: {preset} to t = {start} s with its writers off "
          "(once; cached) ...", flush=True)
    r = JetRun.start(cfg, d, overwrite=True)
    try:
        r.run(progress=True)
    finally:
        r.close()
    (d / "READY").write_text("complete\n")
    return d


def window(src: Path, events: int, threads: int, verlet=None) -> dict:
    with tempfile.TemporaryDirectory(prefix="granjet-jet-bench-") as work:
        run_dir = Path(work, "run")
        # a run's snapshots and ParaView files are not needed to resume it
        shutil.copytree(src, run_dir, ignore=shutil.ignore_patterns("snapshots", "vtk"))
        for d in ("snapshots", "vtk"):
            (run_dir / d).mkdir(exist_ok=True)
        r = JetRun.resume(run_dir,
                          duration=C.load_config(run_dir / "config.toml").run.duration + 1.0)
        r.sim.threads = threads
        if verlet is not None:                          # the list's settings, not the physics
            r.sim.set_verlet(verlet[0] * r.sim.species.diameter, verlet[1])
        r.every["checkpoint"] = 0                        # one checkpoint, at the end
        r.run(progress=False, max_events=2)              # kernels compiled / loaded
        sim = r.sim
        sim.reset_timings()
        steps0, n_free, n_all = sim.step_count, r.scen.n_free(), sim.n_particles
        rebuilds0 = sim.rebuilds
        t0 = time.perf_counter()
        r.run(progress=False, max_events=events)
        r.checkpoint()
        wall = time.perf_counter() - t0
        r.close()
        steps = sim.step_count - steps0
        return dict(wall=wall, steps=steps, t0=sim.time - steps * sim.dt,
                    free=(n_free + r.scen.n_free()) / 2, all=(n_all + sim.n_particles) / 2,
                    fixed=r.scen.n_fixed, timings=dict(sim.timings),
                    rebuilds=sim.rebuilds - rebuilds0)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="examples:\n"
                                        "  python benchmarks/jet.py --start 0.15 --events 40\n"
                                        "  python benchmarks/jet.py --from-run "
                                        "runs/thesis-steady --events 6 --threads 2")
    ap.add_argument("--threads", type=int, default=1, help="numba threads (default %(default)s)")
    ap.add_argument("--start", type=float, default=0.15,
                    help="window start [s] (default %(default)s)")
    ap.add_argument("--events", type=int, default=40,
                    help="boundary events (25 steps each) in the window (default %(default)s)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="windows to run; the fastest is kept (default %(default)s)")
    ap.add_argument("--verlet", type=float, nargs=2, default=None, metavar=("SKIN_D", "STEPS"),
                    help="run the window with this Verlet skin [particle diameters] and "
                         "per-particle shares of STEPS steps (0: one skin for all; "
                         "dpm.Simulation's skin, share_steps) instead of the state's own")
    ap.add_argument("--from-run", type=Path, default=None, metavar="RUN_DIR",
                    help="take the state from this run directory's last checkpoint "
                         "(default: the preset's state at --start)")
    return ap


def main(argv=None):
    ap = build_parser()
    args = ap.parse_args(argv)
    for name in ("threads", "events", "repeat"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} = {getattr(args, name)} is not allowed: must be >= 1")
    if not 0.0 < args.start <= 3.0:
        ap.error(f"--start = {args.start} is not allowed: must be in (0, 3] s")
    print(machine_line(threads=args.threads), flush=True)
    if args.from_run is not None:
        if not (args.from_run / "checkpoint.npz").is_file():
            ap.error(f"--from-run = {str(args.from_run)!r} is not allowed: it holds no "
                     "checkpoint.npz")
        src = args.from_run
    else:
        src = warm_state(args.start)
    if args.verlet is not None and (args.verlet[0] <= 0 or args.verlet[1] < 0):
        ap.error(f"--verlet = {args.verlet} is not allowed: SKIN_D must be > 0 and STEPS >= 0")
    res = min((window(src, args.events, args.threads, args.verlet) for _ in range(args.repeat)),
              key=lambda r: r["wall"])
    wall, steps, t = res["wall"], res["steps"], res["timings"]
    free_ps, all_ps = res["free"] * steps / wall, res["all"] * steps / wall
    state = f"run={args.from_run}" if args.from_run is not None else f"preset={PRESET}"
    print(f"granjet_jet {state} t0={res['t0']:.4f}s steps={steps} threads={args.threads} "
          f"free={res['free']:.0f} fixed={res['fixed']} wall_s={wall:.2f} "
          f"free_particle_steps_per_s={free_ps:.4e} all_particle_steps_per_s={all_ps:.4e} "
          f"rebuilds={res['rebuilds']} events={args.events}"
          + ("" if args.verlet is None else f" verlet={args.verlet[0]:g}d/{args.verlet[1]:g}"))
    phases = {"forces": t["force"], "neighbour lists": t["neighbour"],
              "  of which serial": t["neighbour_serial"], "integration": t["integrate"],
              "insertion/removal events": t.get("boundaries", 0.0),
              "writers": t.get("output", 0.0), "checkpoints": t.get("checkpoint", 0.0)}
    rest = wall - sum(v for k, v in phases.items() if not k.startswith("  "))
    phases["Python and the rest"] = rest
    print(f"{'phase':28s} {'s':>8s} {'share':>7s} {'ms/step':>8s}")
    for k, v in phases.items():
        print(f"{k:28s} {v:8.3f} {100 * v / wall:6.1f}% {1e3 * v / steps:8.3f}")
    print(f"steps per second {steps / wall:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
