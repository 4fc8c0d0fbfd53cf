"""Throughput of the swe 2-D solver in cell-updates per second, optionally beside PyClaw's.

    python benchmarks/swe.py [--n 500] [--steps 100] [--threads T] [--vs-pyclaw]

Problem (the same as benchmarks/pyclaw_dambreak.py): radial dam break, h = 2 inside
r <= 0.5 and 1 outside on [-2.5, 2.5]^2, g = 1, no friction, transmissive lower and wall upper
boundaries, N x N cells, a fixed number of full time steps (each one SSPRK(4,2) step of the
second-order scheme: four flux evaluations, dt = 3 x the stage's CFL step).
cell-updates/s = N^2 steps / wall. The first step (numba compilation / cache load) is not
timed. Our stage dt comes from cfl = 0.45 in ``dt_stage = cfl / (a_x/dx + a_y/dy)``, PyClaw's
dt is its fixed ``0.4 dx / c_max``; the simulated time per wall second, what a user waits
for, is printed for both, and the ratio of each. ``--threads 1`` pins both codes to one
thread (numba's, and OpenMP/BLAS for PyClaw's process).
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from peers import PeerUnavailableError, in_own_process, pyclaw_python

PEER = Path(__file__).resolve().with_name("pyclaw_dambreak.py")


def _import_swe():
    """The swe package. Run as a script, this file's folder comes first on the import path and
    ``import swe`` would find this very file, so the package is loaded from the repository."""
    import importlib.util

    if "swe" in sys.modules and hasattr(sys.modules["swe"], "Grid"):
        return sys.modules["swe"]
    init = Path(__file__).resolve().parents[1] / "swe" / "__init__.py"
    spec = importlib.util.spec_from_file_location("swe", init,
                                                  submodule_search_locations=[str(init.parent)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["swe"] = mod
    spec.loader.exec_module(mod)
    return mod


def ours(n: int, steps: int, cfl: float = 0.45, stages: int | None = None) -> dict:
    swe = _import_swe()

    grid = swe.Grid(n, n, -2.5, 2.5, -2.5, 2.5)
    model = swe.Model(0.0, swe.Coulomb(0.0), g=1.0)
    X, Y = grid.meshgrid()
    h0 = np.where(np.hypot(X, Y) <= 0.5, 2.0, 1.0)
    bc = swe.Boundaries(swe.Transmissive(), swe.Wall(), swe.Transmissive(), swe.Wall())
    st = swe.Stepper(model, grid, h0, 0.0, 0.0, boundaries=bc,
                     **({} if stages is None else {"stages": stages}))
    m0 = st.mass()
    st.step(cfl)  # compile / load cache
    t_sim = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        t_sim += st.step(cfl)
    wall = time.perf_counter() - t0
    h, _, _ = st.state()
    return {"cells": n * n, "steps": steps, "stages": st.stages, "wall_s": wall,
            "cell_updates_per_s": n * n * steps / wall,
            "sim_time_per_wall_s": t_sim / wall, "hmin": float(h.min()), "hmax": float(h.max()),
            "mass_rel_change": abs(st.mass() - m0) / m0}


def _ours_with_threads(threads, n, steps, stages):
    import numba

    if threads is not None:
        numba.set_num_threads(threads)
    return dict(ours(n, steps, stages=stages), threads=numba.get_num_threads())


def ours_isolated(threads, n, steps, stages=None) -> dict:
    """ours() in a process of its own (peers.in_own_process: no thread of ours spins through
    the PyClaw run after it)."""
    return in_own_process(_ours_with_threads, threads, n, steps, stages)


def pyclaw(n: int, steps: int, threads: int | None = None) -> dict:
    if not PEER.is_file():
        raise SystemExit(f"peer script not found: {PEER}")
    env = dict(os.environ)
    if threads is not None:
        env.update(OMP_NUM_THREADS=str(threads), OPENBLAS_NUM_THREADS=str(threads),
                   MKL_NUM_THREADS=str(threads))
    try:                # PyClaw lives in its own cached venv, installed on first use
        python = pyclaw_python()
    except PeerUnavailableError as e:
        raise SystemExit(f"--vs-pyclaw: PyClaw is not available here.\n{e}") from e
    out = subprocess.run([str(python), str(PEER), str(n), str(steps), "classic", "1"],
                         capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise SystemExit(f"PyClaw peer failed:\n{out.stderr}")
    line = out.stdout.strip().splitlines()[-1]
    vals = dict(re.findall(r"(\w+)=([^\s]+)", line))
    dx = 5.0 / n
    dt = 0.4 * dx / (np.sqrt(2.0) + 0.5)
    wall = float(vals["wall_s"])
    return {"line": line, "cell_updates_per_s": float(vals["cell_updates_per_s"]), "wall_s": wall,
            "sim_time_per_wall_s": int(vals["steps"]) * dt / wall}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--n", type=int, default=500, help="cells per side (default 500)")
    p.add_argument("--steps", type=int, default=100, help="timed steps (default 100)")
    p.add_argument("--threads", type=int, default=None, help="numba threads (default: all cores)")
    p.add_argument("--vs-pyclaw", action="store_true", help="also run PyClaw's classic solver")
    p.add_argument("--stages", type=int, default=None,
                   help="SSPRK(s,2) stages (default: swe.solve's)")
    a = p.parse_args(argv)
    if a.n < 4 or a.steps < 1:
        p.error("--n must be >= 4 and --steps >= 1")
    r = ours_isolated(a.threads, a.n, a.steps, a.stages)
    print(f"swe      N={a.n} cells={r['cells']} steps={r['steps']} stages={r['stages']} "
          f"threads={r['threads']} "
          f"wall_s={r['wall_s']:.3f} cell_updates_per_s={r['cell_updates_per_s']:.3e} "
          f"sim_s_per_wall_s={r['sim_time_per_wall_s']:.4f} hmin={r['hmin']:.4f} "
          f"hmax={r['hmax']:.4f} mass_rel_change={r['mass_rel_change']:.1e}")
    if a.vs_pyclaw:
        c = pyclaw(a.n, a.steps, a.threads)
        print(f"pyclaw   {c['line']}")
        print("ratio swe/pyclaw: cell_updates_per_s "
              f"{r['cell_updates_per_s'] / c['cell_updates_per_s']:.2f}x, "
              "simulated time per wall second "
              f"{r['sim_time_per_wall_s'] / c['sim_time_per_wall_s']:.2f}x")


if __name__ == "__main__":
    main()
