#!/usr/bin/env python3
"""granjet on the LAMMPS granular chute benchmark (the state shipped in dpm/data).

    python benchmarks/chute.py [--steps 2000] [--threads 1] [--vs-lammps]

Runs our solver on the chute state for STEPS steps with T numba threads and prints
    granjet_chute steps=S particles=N threads=T loop_s=X particle_steps_per_s=Y
(all particles counted, frozen base included, as LAMMPS does). Kernel compilation / cache
loading and the first force evaluation are excluded and reported on their own line.
With --vs-lammps it also runs LAMMPS's chute benchmark from the same state on T MPI ranks in
the same command (benchmarks/peers.py installs LAMMPS into ~/.cache/granjet-peers on first
use) and prints
    lammps_chute steps=S particles=N threads=T loop_s=X particle_steps_per_s=Y
and the ratio ours / LAMMPS, so both figures come from the same machine state; --repeat N
alternates the two N times and keeps each code's fastest run.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from machine import machine_line  # benchmarks/, this script's own folder
from peers import PeerUnavailableError, in_own_process, lammps_chute

from dpm import kernels as K
from dpm.chute import load_chute


def run_granjet(steps, threads, state=None):
    t0 = time.perf_counter()
    sim = load_chute(state, threads=threads)
    sim.SERIAL_BELOW = 0
    sim.run(steps=1)            # compile or load kernels, first list and forces
    setup = time.perf_counter() - t0
    sim.reset_timings()
    t1 = time.perf_counter()
    sim.run(steps=steps)
    loop = time.perf_counter() - t1
    return sim, loop, setup


def contacts_per_particle(sim) -> float:
    npairs = int(sim.istate[K.IState.N_PAIRS])
    return float((sim.pdelta[:npairs] > 0).sum()) / max(sim.n_free, 1)


def _measure(steps, threads, state):
    sim, loop, setup = run_granjet(steps, threads, state)
    return dict(loop=loop, setup=setup, n_particles=sim.n_particles, n_free=sim.n_free,
                timings=dict(sim.timings), rebuilds=sim.rebuilds,
                pairs=int(sim.istate[K.IState.N_PAIRS]), contacts=contacts_per_particle(sim),
                inner=int(sim.in_count[:sim.n_free].sum()), walls=len(sim.walls),
                angles=bool(sim.track_angles))


def measure_granjet(steps, threads, state=None) -> dict:
    """run_granjet in a process of its own (peers.in_own_process: no thread of ours spins
    through the LAMMPS run after it), returning its figures (loop and setup seconds, particle
    counts, phase timings, rebuilds, pair slots, contacts per free particle)."""
    return in_own_process(_measure, steps, threads, state)


def run_lammps(steps, threads, state=None):
    """(the lammps_chute line, LAMMPS's particle-steps per second)."""
    try:
        t = lammps_chute(steps, threads, state)
    except PeerUnavailableError as e:
        raise SystemExit(f"--vs-lammps: LAMMPS is not available here.\n{e}") from e
    line = (f"lammps_chute steps={t.steps} particles={t.atoms} threads={threads} "
            f"loop_s={t.seconds:.3f} particle_steps_per_s={t.particle_steps_per_s:.4e}")
    return line, t.particle_steps_per_s


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="example:\n  python benchmarks/chute.py --steps 3000 "
                                        "--threads 1 --vs-lammps --repeat 3")
    ap.add_argument("--steps", type=int, default=2000, help="timed steps (default %(default)s)")
    ap.add_argument("--threads", type=int, default=1,
                    help="numba threads of ours, MPI ranks of LAMMPS (default %(default)s)")
    ap.add_argument("--state", type=Path, default=None,
                    help="chute state npz (default: dpm/data/chute_init.npz)")
    ap.add_argument("--vs-lammps", action="store_true",
                    help="run LAMMPS in the same command (default: ours only)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="run each code this many times, alternating, and keep the fastest "
                         "(a shared machine only ever adds time; default %(default)s)")
    return ap


def main(argv=None):
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error(f"--steps = {args.steps} is not allowed: must be >= 1")
    if args.repeat < 1:
        ap.error(f"--repeat = {args.repeat} is not allowed: must be >= 1")
    print(machine_line(threads=args.threads,
                       lammps_ranks=args.threads if args.vs_lammps else 0), flush=True)
    best, lammps_lines = None, []
    for _ in range(args.repeat):
        r = measure_granjet(args.steps, args.threads, args.state)
        if best is None or r["loop"] < best["loop"]:
            best = r
        if args.vs_lammps:
            lammps_lines.append(run_lammps(args.steps, args.threads, args.state))
    loop = best["loop"]
    ours = best["n_particles"] * args.steps / loop
    print(f"setup (compile/cache load + first forces, excluded): {best['setup']:.2f} s")
    print("phases: " + " ".join(f"{k}={v:.3f}s" for k, v in best["timings"].items()) +
          f" rebuilds={best['rebuilds']} pairs={best['pairs']}")
    print(f"granjet_chute steps={args.steps} particles={best['n_particles']} "
          f"threads={args.threads} loop_s={loop:.3f} particle_steps_per_s={ours:.4e}")
    if args.vs_lammps:
        line, theirs = max(lammps_lines, key=lambda lt: lt[1])
        print(line)
        print(f"ratio granjet/lammps threads={args.threads}: {ours / theirs:.2f}"
              + (f" (fastest of {args.repeat} runs each)" if args.repeat > 1 else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
