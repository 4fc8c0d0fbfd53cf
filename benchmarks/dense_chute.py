#!/usr/bin/env python3
"""granjet against LAMMPS on a dense chute flow of the thesis's particles (the jet's regime).

    python benchmarks/dense_chute.py [--particles 45000] [--steps 2000] [--threads 1]
                                     [--vs-lammps] [--repeat N]
    python benchmarks/dense_chute.py --physics [--steps 2000]

The LAMMPS chute benchmark (benchmarks/chute.py) is nearly a gas (~0.1 contacts a particle);
the jet's funnel and plate flow are dense. This state is: a periodic 64 d x 32 d chute at
26.7 deg on a rough base of fixed particles (random, 50 % areal coverage, the jet's base
construction, with a close-packed layer of fixed particles below it in place of the jet's planar
wall), about 20 particle diameters deep, the thesis's particles (d = 0.6 mm,
rho = 1442 kg/m^3, t_c = 4e-4 s, e = 0.6, mu = 0.5, kt/kn = gamma_t/gamma_n = 2/7,
dt = t_c / 50). Both codes get the same contact law in LAMMPS's form (gran/hooke/history: damping
force = m_eff gamma v with gamma = the thesis's pair dashpot / (m/2), so free pairs see the
thesis's dashpot exactly; lever arm = radius; `fix freeze` base) and start from the very same
doubles. The state is built once by our solver (lattice poured on the base, settled 0.05 s)
and cached in ``~/.cache/granjet-bench/`` (``GRANJET_BENCH_DIR``).

--particles sets the size: the box's floor grows with it at the same 2:1 aspect and depth
(64 d x 32 d holds 45,414 free particles; ``--particles 300000``, 164 d x 82 d, holds ~300,000,
the size of the thesis jet's late state, whose arrays do not fit in the 32 MB L3 as the 45k
chute's do). The state is built once per size (the settling pour of 0.05 s is timed and
printed).

Prints ``granjet_dense ... particle_steps_per_s=Y`` (all particles, base included, as LAMMPS
counts) and, with --vs-lammps, the LAMMPS line (same steps, T MPI ranks for T threads) and
``ratio ours/LAMMPS = R``; --repeat alternates the codes and keeps each one's fastest run.
--physics compares the kinetic energies and the mean down-slope velocity after --steps steps with
two LAMMPS neighbour settings (their spread is the yardstick).

The granjet line names the OpenMP wait policy it ran under (``omp_wait=``): PASSIVE unless
OMP_WAIT_POLICY is exported (ACTIVE keeps an idle thread spinning between the kernels, as an MPI
rank polls; docs/performance.md measures both). Each granjet run is a process of its own
(chute.measure_granjet, peers.in_own_process), so no thread of ours spins through the LAMMPS
run that follows it.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import tempfile
import time
from pathlib import Path

import numpy as np
from chute import contacts_per_particle, measure_granjet
from chute_physics import OUTPUT
from machine import machine_line
from peers import PeerUnavailableError, chute_input, lammps, loop_time, write_lammps_data

from dpm.chute import load_chute, read_state
from dpm.jet import rough_base_positions
from dpm.species import Species
from granjet.atomic import atomic_path

D = 6.0e-4                       # particle diameter, m
RHO = 1442.0                     # kg/m^3
ANGLE = 26.7                     # deg
LX, LY, DEPTH = 64, 32, 20       # the default box and flow depth in diameters
FREE_DEFAULT = 45414             # free particles the default box holds (measured)
SETTLE_S = 0.05                  # s of our solver from the lattice to the benchmark state
SETTINGS = {"skin 0.3 d, check every step": dict(skin=0.3, every=1, check=True),
            "skin 0.1 d, check every step": dict(skin=0.1, every=1, check=True)}


def cache_dir() -> Path:
    return Path(os.environ.get("GRANJET_BENCH_DIR", Path.home() / ".cache" / "granjet-bench"))


def thesis_constants() -> dict:
    """The thesis's species as gran/hooke/history constants (LAMMPS damping convention)."""
    sp = Species(diameter=D, density=RHO, collision_time=4e-4, restitution=0.6, friction=0.5,
                 kt_over_kn=2 / 7, gt_over_gn=2 / 7)
    m = RHO * math.pi * D**3 / 6.0
    kn, gamma = sp.kn, sp.gamma_n                       # N/m, kg/s, for a free pair
    gamma_n = gamma / (0.5 * m)                         # per unit m_eff, 1/s
    return dict(kn=kn, kt=2 / 7 * kn, gamma_n=gamma_n, gamma_t=2 / 7 * gamma_n, mu=0.5,
                dt=sp.timestep, gravity=9.81, angle_deg=ANGLE)


def box_for(particles: int) -> tuple[int, int]:
    """The floor (LX, LY) in diameters that holds about `particles` free particles at the
    default's depth and 2:1 aspect (even numbers, so the close-packed under-layer tiles)."""
    s = math.sqrt(particles / FREE_DEFAULT)
    return 2 * max(4, round(LX * s / 2)), 2 * max(2, round(LY * s / 2))


def build_state(path: Path, lx_d: int = LX, ly_d: int = LY) -> Path:
    """Pour a lattice on a rough base with our solver and save the chute state (npz)."""
    c = thesis_constants()
    rng = np.random.default_rng(2024)
    lx, ly = lx_d * D, ly_d * D
    base = rough_base_positions((0.0, lx), (0.0, ly), D, 0.50, rng, z=0.0)
    # below it a close-packed layer plays the part of the jet's planar wall (nothing falls
    # through the rough layer's gaps), as frozen particles both codes treat alike
    hx, hy = lx_d, int(round(ly_d / (math.sqrt(3) / 2)))
    under = np.array([[(i + 0.5 * (j % 2)) * lx / hx, j * ly / hy, -0.5 * D]
                      for j in range(hy) for i in range(hx)])
    base = np.vstack([base, under])
    a = 1.1 * D                                          # lattice spacing: no overlaps
    # layers for DEPTH diameters once packed at phi ~0.58: particles per area = 1 / a^2 a layer
    nx, ny = int(lx / a), int(ly / a)
    nz = int(round(DEPTH * 0.58 * 6.0 / math.pi * (a / D) ** 2))
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1)
    free = (g.reshape(-1, 3) + 0.5) * [lx / nx, ly / ny, a] + [0.0, 0.0, 0.6 * D]
    free += rng.uniform(-0.02 * D, 0.02 * D, free.shape)
    box = np.array([[0.0, lx], [0.0, ly], [-1.5 * D, (nz + 4) * a]])
    state = dict(box=box, position=np.vstack([free, base]),
                 velocity=np.zeros((len(free) + len(base), 3)),
                 omega=np.zeros((len(free) + len(base), 3)),
                 diameter=np.full(len(free) + len(base), D),
                 density=np.full(len(free) + len(base), RHO),
                 fixed=np.r_[np.zeros(len(free), bool), np.ones(len(base), bool)],
                 **{k: np.array(v) for k, v in c.items()})
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path.with_suffix(".lattice.npz")) as tmp, open(tmp, "wb") as f:
        np.savez(f, **state)         # a file object: savez would add .npz to a bare name
    sim = load_chute(path.with_suffix(".lattice.npz"))
    print(f"building the dense state: {sim.n_particles} particles ({len(base)} base), "
          f"settling {SETTLE_S} s with granjet ...", flush=True)
    t0 = time.perf_counter()
    sim.run(duration=SETTLE_S, progress=True)
    print(f"settled in {time.perf_counter() - t0:.0f} s", flush=True)
    state.update(position=sim.positions, velocity=sim.velocities, omega=sim.angular_velocities)
    # a few particles bounce above the lattice's top: LAMMPS refuses atoms outside the box
    state["box"][2, 1] = max(state["box"][2, 1], float(sim.positions[:, 2].max()) + 2 * D)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **state)
    path.with_suffix(".lattice.npz").unlink()
    return path


def dense_state(particles: int = FREE_DEFAULT) -> Path:
    lx, ly = (LX, LY) if particles == FREE_DEFAULT else box_for(particles)
    path = cache_dir() / f"dense_chute_{lx}x{ly}x{DEPTH}_v2.npz"
    return path if path.is_file() else build_state(path, lx, ly)


def traffic(r: dict) -> dict[str, float]:
    """Bytes a step must move to and from memory at least, per free particle, by phase, when
    the state does not fit in the cache (nothing survives in it from one step to the next):
    every array a kernel reads once, every array it writes twice (the write-allocate read and
    the write back); the partner b of a pair is assumed in cache (the rows are cell-sorted).
    A model of the kernels' streams, not a counter reading: set against the STREAM probe
    (benchmarks/stream.py) it says how near the phase runs to the memory's bandwidth."""
    n = r["n_free"]
    inner, contacts = r["inner"] / n, r["contacts"]
    force = (5 * 8 + 3 * 24        # nbr_start, in_count, rad, invm (+ pdelta of row) | pos vel omg
             + 2 * 2 * 24          # frc, trq: read-modify-write
             + inner * (8 + 8 + 8)                 # in_k, nbr_j, pdelta of every inner pair
             + contacts * (2 * 24 + 2 * 24 + 8))   # hist rw, pf written, pdelta written
    integrate = (4 * 2 * 24        # pos, vel, omg, disp: read-modify-write
                 + 2 * 2 * 24      # frc, trq read, then cleared
                 + 3 * 8           # mass, invm, invI
                 + (2 * 24 if r["angles"] else 0)
                 + r["walls"] * 2 * 2 * 24)        # wall springs and forces cleared
    return dict(force=force, integrate=integrate)


def run_lammps(steps, nprocs, state, skin=0.3, every=1, check=True, output="thermo 1000"):
    """LAMMPS on the same state: (loop time, the log's text)."""
    s = read_state(state)
    with tempfile.TemporaryDirectory(prefix="granjet-lammps-dense-") as work:
        write_lammps_data(s, Path(work, "data.chute"))
        Path(work, "in.chute").write_text(chute_input(s, skin=skin * D, every=every, check=check,
                                                      output=output))
        try:
            lammps(nprocs, ["-var", "nsteps", str(steps), "-in", "in.chute", "-log",
                            "log.lammps"], work)
        except PeerUnavailableError as e:
            raise SystemExit(f"--vs-lammps: LAMMPS is not available here.\n{e}") from e
        log = Path(work, "log.lammps").read_text()
    return loop_time(log), log


def physics(steps, state):
    results = {}
    for name, kw in SETTINGS.items():
        _, log = run_lammps(steps, 1, state, output=OUTPUT.format(steps=steps), **kw)
        rows = re.findall(r"^\s*(\d+)\s+([-0-9.eE+]+)\s+([-0-9.eE+]+)\s+([-0-9.eE+]+)\s*$",
                          log, re.M)
        step, ke, rot, vx = rows[-1]
        assert int(step) == steps
        results[f"LAMMPS {name}"] = (float(ke), float(rot), float(vx))
    sim = load_chute(state)
    sim.run(steps=steps)
    free = ~sim.fixed
    m, v, w = sim.masses[free], sim.velocities[free], sim.angular_velocities[free]
    ke = 0.5 * np.sum(m * np.sum(v**2, axis=1))
    rot = 0.5 * np.sum(0.4 * m * sim.radii[free] ** 2 * np.sum(w**2, axis=1))
    results["granjet"] = (ke, rot, float(np.sum(m * v[:, 0]) / np.sum(m)))
    print(f"after {steps} steps from {state.name} ({sim.n_particles} particles, "
          f"{contacts_per_particle(sim):.2f} contacts per free particle):")
    print(f"{'run':40s} {'KE_trans (J)':>16s} {'KE_rot (J)':>16s} {'mean u_x (m/s)':>16s}")
    for name, (a, b, c) in results.items():
        print(f"{name:40s} {a:16.10e} {b:16.10e} {c:16.12f}")
    lam = np.array([results[f"LAMMPS {k}"] for k in SETTINGS])
    spread, dev = np.abs(lam[0] - lam[1]), np.abs(np.array(results["granjet"]) - lam.mean(0))
    for i, q in enumerate(("KE_trans", "KE_rot", "mean u_x")):
        scale = abs(lam[:, i].mean())
        print(f"{q:9s}: LAMMPS spread {spread[i] / scale:.2e} (relative), granjet - LAMMPS mean "
              f"{dev[i] / scale:.2e} -> {'within' if dev[i] <= spread[i] else 'OUTSIDE'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="examples:\n"
                                        "  python benchmarks/dense_chute.py --steps 1000 "
                                        "--vs-lammps --repeat 2\n"
                                        "  python benchmarks/dense_chute.py --particles 300000 "
                                        "--steps 500 --vs-lammps --threads 2\n"
                                        "  python benchmarks/dense_chute.py --physics")
    ap.add_argument("--particles", type=int, default=FREE_DEFAULT,
                    help="free particles of the state, about (default %(default)s: the 64 d x "
                         "32 d chute)")
    ap.add_argument("--steps", type=int, default=2000, help="timed steps (default %(default)s)")
    ap.add_argument("--threads", type=int, default=1,
                    help="numba threads of ours, MPI ranks of LAMMPS (default %(default)s)")
    ap.add_argument("--vs-lammps", action="store_true",
                    help="run LAMMPS in the same command (default: ours only)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="alternate the codes this many times and keep each one's fastest run "
                         "(default %(default)s)")
    ap.add_argument("--physics", action="store_true",
                    help="compare energies with two LAMMPS neighbour settings instead of timing")
    return ap


def main(argv=None):
    ap = build_parser()
    args = ap.parse_args(argv)
    for name in ("steps", "threads", "repeat"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} = {getattr(args, name)} is not allowed: must be >= 1")
    if not 1000 <= args.particles <= 5_000_000:
        ap.error(f"--particles = {args.particles} is not allowed: must be 1000-5000000")
    print(machine_line(threads=args.threads,
                       lammps_ranks=args.threads if (args.vs_lammps or args.physics) else 0),
          flush=True)
    state = dense_state(args.particles)
    if args.physics:
        return physics(args.steps, state)
    best, theirs = None, None
    for _ in range(args.repeat):
        # ours in a process of its own: no thread of ours is left spinning through LAMMPS's run
        r = measure_granjet(args.steps, args.threads, state)
        if best is None or r["loop"] < best["loop"]:
            best = r
        if args.vs_lammps:
            lt, _ = run_lammps(args.steps, args.threads, state)
            if theirs is None or lt.seconds < theirs.seconds:
                theirs = lt
    loop = best["loop"]
    ours = best["n_particles"] * args.steps / loop
    print(f"setup (compile/cache load + first forces, excluded): {best['setup']:.2f} s")
    print("phases: " + " ".join(f"{k}={v:.3f}s" for k, v in best["timings"].items())
          + f" rebuilds={best['rebuilds']} contacts_per_free_particle={best['contacts']:.2f}")
    b = traffic(best)
    per_step = {k: best["timings"][k] for k in ("force", "integrate")}
    print("memory traffic (model, bytes per free particle-step; achieved GB/s): " + " ".join(
        f"{k}={v:.0f}B ({v * best['n_free'] * args.steps / max(per_step[k], 1e-12) / 1e9:.2f}"
        " GB/s)" for k, v in b.items())
        + f" inner_pairs_per_free_particle={best['inner'] / best['n_free']:.2f}")
    print(f"granjet_dense steps={args.steps} particles={best['n_particles']} free={best['n_free']} "
          f"threads={args.threads} omp_wait={os.environ.get('OMP_WAIT_POLICY', '-')} "
          f"loop_s={loop:.3f} particle_steps_per_s={ours:.4e}")
    if args.vs_lammps:
        print(f"lammps_dense steps={theirs.steps} particles={theirs.atoms} procs={theirs.procs} "
              f"loop_s={theirs.seconds:.3f} particle_steps_per_s={theirs.particle_steps_per_s:.4e}")
        print(f"ratio ours/LAMMPS = {ours / theirs.particle_steps_per_s:.2f} "
              f"(threads={args.threads} vs {args.threads} MPI ranks"
              + (f", fastest of {args.repeat} runs each)" if args.repeat > 1 else ")"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
