"""``granjet compare RUN_DIR [--swe SWE.nc] --out OUT``: coarse-grain a DPM run, measure, plot.

(``python -m compare`` is the same command.)

Writes to OUT (each file atomically):
  dpm_fields.nc      time-averaged Fields (model="dpm") with h_err/speed_err (5.12)
  dpm_per_time.nc    per-snapshot Fields on (time, y, x)            [with --per-time]
  metrics.json       ShockMetrics of the DPM (and SWE) Fields, one-line summaries, section
                     fluxes, and the DPM metrics' error bars over --windows time windows
  top_views.png      h and Fr with the Fr = 1 line, DPM and SWE side by side (figs 5.12-5.14)
RUN_DIR is a run directory with ``snapshots/snap_*.npz``, or a MercuryDPM ``NAME.data`` file
(with ``NAME.fstat`` beside it; needs --particle-density).

Only the flow on the plate is coarse-grained (compare.coarse_grain.plate_flow): free particles
more than --z-cut-per-d diameters above the base (the funnel's contents, the free-falling
column) are left out, and below that the grains still falling at more than --column-fraction
of the jet's normal impact speed (the column's foot; its contacts with the layer are kept as
the force density f_col); the rule is written into the Fields' ``plate_flow_rule`` attr. The
Fields carry the depth-integrated momentum-budget fields (compare.budget) and the basal
velocity u_base, from which compare.metrics takes the stagnation point.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time as _time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dpm.io import list_snapshots
from granjet.errors import ConfigError, GranjetError, PhiEstimationError
from granjet.fields import read_fields, single_precision, write_netcdf

from .coarse_grain import (
    CGGrid,
    CGParams,
    load_snapshot,
    reduce_plate_flow,
    section_flux,
    snapshot_from_mercury,
)
from .metrics import shock_metrics, spread
from .plots import top_views

THESIS_PHI_BOX = (0.10, 0.15, 0.05, 0.10)
EXAMPLES = """examples:
  granjet compare runs/quick --out runs/quick_cmp
  granjet compare runs/quick --swe runs/swe_quick.nc --out runs/compare_quick
  granjet compare run/jet.data --particle-density 1442 --inclination-deg 26.7 --out cmp"""


def _atomic_json(obj, path: Path) -> None:
    from granjet.atomic import atomic_open
    with atomic_open(path) as fh:
        json.dump(obj, fh, indent=2, default=float)


def _snapshots(args):
    src = Path(args.run_dir)
    if src.suffix == ".data":
        if args.particle_density is None:
            raise ConfigError("a MercuryDPM .data input needs --particle-density [kg/m^3]")
        from dpm.io import read_data, read_fstat  # the readers live with the writers
        steps = read_data(src)
        fpath = src.with_suffix(".fstat")
        fall = read_fstat(fpath) if fpath.is_file() else []
        # .data and .fstat may be written at different intervals: pair them by time
        ft = np.array([f["time"] for f in fall])
        fsteps = []
        for d in steps:
            k = int(np.argmin(np.abs(ft - d["time"]))) if ft.size else -1
            ok = k >= 0 and abs(ft[k] - d["time"]) <= 1e-9 * max(1.0, abs(d["time"]))
            fsteps.append(fall[k] if ok else None)
        inc = args.inclination_deg if args.inclination_deg is not None else float("nan")
        zeta = math.radians(inc if math.isfinite(inc) else 0.0)
        grav = [9.81 * math.sin(zeta), 0.0, -9.81 * math.cos(zeta)]
        snaps = [snapshot_from_mercury(d, f, particle_density=args.particle_density,
                                       gravity=grav, inclination_deg=inc)
                 for d, f in zip(steps, fsteps, strict=True)]
        return [snaps[k] for k in _window(np.array([s["time"] for s in snaps]), args)]
    from dpm.io import lammps as lmp_io  # an exported LAMMPS jet (dpm.lammps): its dumps
    if lmp_io.is_lammps_run(src):
        from .coarse_grain import validate_snapshot
        dumps, meta = lmp_io.list_dumps(src), lmp_io.read_meta(src)
        if not dumps:
            raise ConfigError(f"run_dir = {str(src)!r} has no LAMMPS dumps dump/snap_*.txt: "
                              "run LAMMPS in it first (docs/lammps.md)")
        return [validate_snapshot(lmp_io.read_lammps_snapshot(dumps[k], meta))
                for k in _window(lmp_io.dump_times(src), args)]
    paths = list_snapshots(src)
    if not paths:
        raise ConfigError(f"run_dir = {str(src)!r} has no snapshots/snap_*.npz")
    # a long run holds hundreds of snapshots of ~30 MB: read the times first, load what is used
    times = []
    for p in paths:
        with np.load(p) as z:
            times.append(float(z["time"]))
    keep = _window(np.array(times), args)
    return LazySnapshots([paths[k] for k in keep])


class LazySnapshots(Sequence):
    """Snapshot files read when used, the last one read kept: the reduction passes over them
    once, so memory holds one snapshot, not the window's (11 snapshots of thesis-hf75, 342,000
    particles each with the fixed ones, took 1.96 GB at once; the kinetic jet's 0.5 s window
    is 51 of ~580,000)."""

    def __init__(self, paths):
        self.paths = list(paths)
        self._last = (None, None)

    def __len__(self):
        return len(self.paths)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return LazySnapshots(self.paths[k])
        k = range(len(self.paths))[k]                  # negative indices, IndexError
        if self._last[0] != k:
            self._last = (None, None)                   # the old one freed before the read
            self._last = (k, load_snapshot(self.paths[k]))
        return self._last[1]


def _window(times: np.ndarray, args) -> np.ndarray:
    """Indices of the snapshots in [t_start, t_end], every --stride-th."""
    t_start = args.t_start if args.t_start is not None else times[0] + 0.5 * (times[-1] - times[0])
    t_end = args.t_end if args.t_end is not None else times[-1]
    keep = np.flatnonzero((times >= t_start - 1e-12) & (times <= t_end + 1e-12))[::args.stride]
    if keep.size == 0:
        raise ConfigError(f"--t-start {t_start} / --t-end {t_end} leave no snapshot (times "
                          f"{times[0]}..{times[-1]})")
    return keep


def _default_phi_box(extent):
    x0, x1, y0, y1 = extent
    b = THESIS_PHI_BOX
    if b[0] >= x0 and b[1] <= x1 and b[2] >= y0 and b[3] <= y1:
        return b
    # smaller (quick) domains: the down-slope third, middle third across
    return (x0 + 2 * (x1 - x0) / 3, x1, y0 + (y1 - y0) / 3, y0 + 2 * (y1 - y0) / 3)


def _select(args):
    return _snapshots(args)


def _coarse_grain(args, snaps):
    box = np.asarray(snaps[-1].get("box", np.zeros((3, 2))), float)
    extent = tuple(args.extent) if args.extent else (box[0, 0], box[0, 1], box[1, 0], box[1, 1])
    if not (extent[1] > extent[0] and extent[3] > extent[2]):
        raise ConfigError(f"extent = {extent!r} is empty; pass --extent x0 x1 y0 y1")
    d = float(2 * np.mean(snaps[-1]["radius"][~snaps[-1]["fixed"]]))
    z_cut = args.z_cut_per_d * d
    grid = CGGrid.plate(*extent, dx=args.dx)
    params = CGParams(width=args.width, kernel=args.kernel)
    phi = "auto" if args.phi == "auto" else float(args.phi)
    phi_box = tuple(args.phi_box) if args.phi_box else _default_phi_box(extent)
    res, rule, cvz = reduce_plate_flow(
        snaps, grid, params, z_cut=z_cut, column_fraction=args.column_fraction,
        base_layer=args.base_layer_per_d * d, phi=phi, phi_box=phi_box,
        min_count=args.min_count, n_windows=min(args.windows, len(snaps)),
        attrs={"source_run": str(args.run_dir)})
    cg = {"phi": res.fields.attrs["phi"], "phi_box_m": list(phi_box), "width_m": args.width,
          "kernel": args.kernel, "dx_m": args.dx, "n_snapshots": len(snaps),
          "time_window_s": [float(snaps[0]["time"]), float(snaps[-1]["time"])],
          "z_cut_m": z_cut, "plate_flow_rule": rule,
          "base_layer_m": args.base_layer_per_d * d, "column_vz_m_s": cvz,
          "n_windows": len(res.windows), "min_count_5_13": args.min_count}
    return res, cg


def run(args) -> dict:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = _time.perf_counter()
    snaps = _select(args)
    res, cg = _coarse_grain(args, snaps)
    f = res.fields
    f.attrs["engine"] = str(snaps[-1].get("engine", "granjet"))   # which code made the run
    res.per_time.attrs["engine"] = f.attrs["engine"]
    if args.single:     # measure what the single-precision file will give back
        f = single_precision(f)
        res.windows = [single_precision(w) for w in res.windows]
    write_netcdf(f, out / "dpm_fields.nc", single=args.single)
    if args.per_time:
        write_netcdf(res.per_time, out / "dpm_per_time.nc", single=args.single)
    m_dpm, s_dpm = shock_metrics(f)
    stag = (m_dpm.stagnation_x_m, m_dpm.stagnation_y_m)
    wins = [shock_metrics(w, stagnation=None)[0] for w in res.windows] if len(res.windows) > 1 \
        else []
    flux = section_flux(f, "x", particle_mass=float(f.attrs["particle_mass_kg"]))
    result = {"dpm": m_dpm.to_dict(), "summary": {"dpm": s_dpm}, "dpm_cg": cg,
              "dpm_windows": [w.to_dict() for w in wins],
              "dpm_spread": spread(wins) if len(wins) >= 2 else None,
              "dpm_stagnation_m": list(stag),
              "dpm_flux_x": {"x_m": f["x"].values.tolist(),
                             "particles_per_s": flux.values.tolist()}}
    fl, labels, ms = [f], ["DPM (coarse-grained)"], [m_dpm]
    if args.swe:
        swe = read_fields(args.swe)
        m_swe, s_swe = shock_metrics(swe)
        result["swe"] = m_swe.to_dict()
        result["summary"]["swe"] = s_swe
        fl.append(swe)
        labels.append("SWE")
        ms.append(m_swe)
    top_views(fl, out / "top_views.png", labels=labels, metrics=ms)
    result["wall_s"] = _time.perf_counter() - t0
    _atomic_json(result, out / "metrics.json")
    return result


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granjet compare", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=EXAMPLES)
    ap.add_argument("run_dir", help="DPM run directory (snapshots/snap_*.npz) or NAME.data")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--swe", help="shallow-flow Fields NetCDF to compare with (default: none)")
    ap.add_argument("--width", type=float, default=0.0025, help="CG width w [m] (default 0.0025)")
    ap.add_argument("--kernel", choices=("gaussian", "lucy"), default="gaussian",
                    help="coarse-graining kernel (default gaussian)")
    ap.add_argument("--dx", type=float, default=0.001, help="grid spacing [m] (default 0.001)")
    ap.add_argument("--extent", type=float, nargs=4, metavar=("X0", "X1", "Y0", "Y1"),
                    help="grid extent [m] (default: the snapshot box)")
    ap.add_argument("--phi", default="auto",
                    help="typical volume fraction, or 'auto': (5.5) in --phi-box (default auto)")
    ap.add_argument("--phi-box", type=float, nargs=4, metavar=("X0", "X1", "Y0", "Y1"),
                    help="box for phi='auto' [m] (default: thesis box 0.10-0.15 x 0.05-0.10)")
    ap.add_argument("--t-start", type=float, help="average snapshots from this time [s] "
                                                  "(default: the second half of the run)")
    ap.add_argument("--t-end", type=float, help="average snapshots up to this time [s] "
                                                "(default: the last)")
    ap.add_argument("--stride", type=int, default=1,
                    help="use every n-th snapshot (default 1: all)")
    ap.add_argument("--min-count", type=float, default=10.0,
                    help="leave cells with fewer particles (5.13) out of the steady-state "
                         "error maps (5.12) (default 10)")
    ap.add_argument("--z-cut-per-d", type=float, default=15.0,
                    help="plate flow: free particles at most this many diameters above the "
                         "base (default 15)")
    ap.add_argument("--column-fraction", type=float, default=0.6,
                    help="falling-column rule: leave out free particles moving towards the "
                         "plate faster than this fraction of the jet's normal impact speed "
                         "sqrt(2 g H_f) cos(zeta), in [0, 1); 0 keeps the column (default 0.6)")
    ap.add_argument("--base-layer-per-d", type=float, default=2.0,
                    help="basal velocity u_base from the free particles at most this many "
                         "diameters above the box bottom (the base grains' centres are one "
                         "diameter above it; default 2.0)")
    ap.add_argument("--windows", type=int, default=4,
                    help="independent time windows for the DPM metrics' error bars (default 4)")
    ap.add_argument("--single", action="store_true",
                    help="store the fields in single precision (float32: 7 digits, far below "
                         "the coarse-graining's noise; half the bytes) and measure the rounded "
                         "values, so the metrics are what the file gives (default: float64)")
    ap.add_argument("--per-time", action="store_true",
                    help="also write dpm_per_time.nc (default: off)")
    ap.add_argument("--particle-density", type=float,
                    help="particle density [kg/m^3] of a MercuryDPM input (required there)")
    ap.add_argument("--inclination-deg", type=float,
                    help="plate inclination [deg] of a MercuryDPM input (default: unknown, "
                         "NaN)")
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.stride < 1:
        ap.error(f"--stride {args.stride} must be >= 1")
    if args.windows < 1:
        ap.error(f"--windows {args.windows} must be >= 1")
    if not (0.0 <= args.column_fraction < 1.0):
        ap.error(f"--column-fraction {args.column_fraction} must be in [0, 1)")
    if not (args.base_layer_per_d > 0):
        ap.error(f"--base-layer-per-d {args.base_layer_per_d} must be > 0")
    try:
        res = run(args)
    except PhiEstimationError as e:
        print(f"error: {e}\n  give the typical volume fraction instead: --phi VALUE in (0, 1), "
              "or a --phi-box where the flow is dense", file=sys.stderr)
        return 2
    except (ValueError, GranjetError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for s in res["summary"].values():
        print(s)
    print(f"wrote {args.out}/dpm_fields.nc, metrics.json, top_views.png in {res['wall_s']:.1f} s")
    return 0
