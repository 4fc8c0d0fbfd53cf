"""Johnson & Gray's (2011) regimes with our shallow-flow model: their jet on the inclined plate
(swe.jg2011: the glass-bead Pouliquen-Forterre law, D = 15 mm, the funnel-law flux, free fall
from H_f, the inviscid impact, Outflow sides), each case run to a steady state, classified and
set beside Johnson & Gray's numbers (docs/jg2011.md).

    python -m studies.jg2011 --out DIR [--cell-size 2e-3] [--t-end 10] [--cases NAME ...]

Writes DIR/jg2011.json (one row per case: inputs, steady time, the Froude level whose contour
closes around the jet, the regime, lengths, width, depths, wall time; and J&G's values),
DIR/jg2011.png (regime over (zeta, H_f), lengths beside J&G's) and DIR/<case>.png (top views of
h and Fr). Each case is a few minutes on one core at 2 mm cells.

Classification (compare.metrics, the region's Froude level ``froude_level`` raised in steps):
the region is the connected ``Fr > level`` component down-slope of the stagnation point, at
the lowest level in LEVELS whose contour closes around the jet down-slope
(``regime(...)["enclosed"]``). Level 1: the Fr = 1 line closes on the plate (it may lie
outside the shock, round the supercritical flow behind it). A level above 1: the flow behind
the whole shock stays supercritical to the plate's edges and only a higher contour closes.
The shape on that contour is compare.metrics' end-width class (teardrop below 0.5). No level
closes: ``none``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from granjet import provenance

#: Froude levels tried in turn; the gaps are the spread of the post-shock Froude number
#: (1-6 behind the teardrop's shock at 26.7 deg) below the sheet's (7-13).
LEVELS = (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0)
#: name -> (inclination_deg, fall_height_m): the trend of J&G's regime diagram: steep
#: slopes (teardrop), shallower ones (blunted), too shallow (no enclosed region), and the fall
#: height at the reference inclination.
CASES = {
    "21.5deg_50mm": (21.5, 0.05),
    "23deg_50mm": (23.0, 0.05),
    "24.5deg_50mm": (24.5, 0.05),
    "26.7deg_50mm": (26.7, 0.05),
    "26.7deg_75mm": (26.7, 0.075),
    "28deg_50mm": (28.0, 0.05),
    "23deg_75mm": (23.0, 0.075),
}
#: The default run (about 10 minutes on one core): the inclination trend at H_f = 50 mm and
#: the fall height at 26.7 deg.
DEFAULT_CASES = ("26.7deg_50mm", "23deg_50mm", "26.7deg_75mm", "24.5deg_50mm", "21.5deg_50mm")
#: Johnson & Gray's measured values as docs/design.md section 2 quotes them: lengths [m],
#: depths [m].
JG2011 = {"teardrop_length_26.7deg_m": 0.26, "blunted_length_m": (0.04, 0.10),
          "width_m": 0.06, "depth_inside_m": 1e-3, "depth_outside_m": 14e-3}


def classify(fields, stagnation, levels=LEVELS):
    """(level, ShockMetrics, regime dict) at the lowest Froude level whose region closes
    down-slope; the last level's with ``level = None`` when none does."""
    from compare.metrics import regime, shock_metrics
    for level in levels:
        m, _ = shock_metrics(fields, stagnation=stagnation, froude_level=level)
        r = regime(fields, m, froude_level=level)
        if r["enclosed"]:
            return level, m, r
    return None, m, r


def run_case(name, zeta, hf, out: Path, cell_size: float, t_end: float, steady_tol: float):
    import swe
    from compare.plots import top_views
    sc = swe.jg2011(zeta, hf, cell_size_m=cell_size)
    t0 = time.perf_counter()
    sol = sc.solve(t_end, n_out=max(1, round(t_end / 0.5)), steady_tol=steady_tol,
                   steady_interval=0.1, progress=False, attrs={"case": name})
    wall = time.perf_counter() - t0
    # the region is measured from the down-slope edge of the supply annulus (studies.swe_jet)
    stag = (sc.impact_x + sc.impact_radius + sc.grid.dx, sc.impact_y)
    level, m, r = classify(sol.fields, stag)
    regime = "none" if level is None else r["regime"]
    top_views([sol.fields], out / f"{name}.png", labels=[f"swe {name}"], metrics=[m])
    mm = lambda v: None if v is None or not math.isfinite(v) else round(1e3 * v, 2)  # noqa: E731
    row = {"case": name, "inclination_deg": zeta, "fall_height_m": hf,
           "volume_flux_m3_s": sc.volume_flux, "impact_speed_m_s": sc.impact_speed,
           "jet_radius_m": sc.jet_radius, "grid": [sc.grid.nx, sc.grid.ny],
           "cell_size_m": cell_size, "steps": sol.steps, "wall_s": round(wall, 1),
           "steady_time_s": sol.steady_time, "steady_rate_per_s": sol.steady_rate,
           "froude_level": level, "regime": regime,
           "fr1_closes": level == 1.0,
           "length_mm": mm(m.length_m) if level else None,
           "length_end_mm": mm(m.length_end_m) if level else None,
           "max_width_mm": mm(m.max_width_m) if level else None,
           "h_min_mm": mm(m.h_min_m) if level else None,
           "h_inside_mm": mm(m.h_mean_inside_m) if level else None,
           "h_around_mm": mm(m.h_mean_around_m) if level else None,
           "end_width_ratio": (round(m.end_width_ratio, 3) if level and
                               math.isfinite(m.end_width_ratio) else None)}
    print(json.dumps(row), flush=True)
    return row


def figure(rows, path: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from compare.plots import save_png
    marks = {"teardrop": ("v", "tab:red"), "blunted": ("s", "tab:blue"), "none": ("x", "k")}
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for r in rows:
        mk, c = marks[r["regime"]]
        a.scatter(r["inclination_deg"], 1e3 * r["fall_height_m"], marker=mk, c=c, s=60)
        if r["length_end_mm"] is not None:
            b.scatter(r["inclination_deg"], r["length_end_mm"], marker=mk, c=c, s=60,
                      label=f"ours, H_f {1e3 * r['fall_height_m']:g} mm")
    for k, (mk, c) in marks.items():
        a.scatter([], [], marker=mk, c=c, label=k)
    a.set(xlabel="inclination zeta [deg]", ylabel="fall height H_f [mm]",
          title="regime (ours)")
    a.legend(fontsize=8)
    b.axhline(1e3 * JG2011["teardrop_length_26.7deg_m"], color="tab:red", ls="--",
              label="J&G teardrop, 26.7 deg")
    b.axhspan(*(1e3 * v for v in JG2011["blunted_length_m"]), color="tab:blue", alpha=0.15,
              label="J&G blunted range")
    b.set(xlabel="inclination zeta [deg]", ylabel="length, stagnation to end [mm]",
          title="lengths beside Johnson & Gray's")
    h, lab = b.get_legend_handles_labels()
    seen = dict(zip(lab, h, strict=True))
    b.legend(seen.values(), seen.keys(), fontsize=8)
    fig.tight_layout()
    save_png(fig, path)


def _machine() -> dict:
    cpu = ""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        cpu = next((ln.split(":", 1)[1].strip() for ln in out.splitlines()
                    if ln.startswith("Model name")), "")
    except OSError:
        pass
    return {"cpu": cpu or platform.processor(), "commit": provenance.commit(),
            "numba_threads": os.environ.get("NUMBA_NUM_THREADS", "default"),
            "date": time.strftime("%Y-%m-%d")}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--cell-size", type=float, default=2e-3, help="grid spacing [m]")
    p.add_argument("--t-end", type=float, default=10.0, help="longest simulated time [s]")
    p.add_argument("--steady-tol", type=float, default=0.02,
                   help="steady when |dh|_1 / (|h|_1 dt) falls below this [1/s]")
    p.add_argument("--cases", nargs="+", default=list(DEFAULT_CASES), choices=list(CASES))
    a = p.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    rows = [run_case(n, *CASES[n], a.out, a.cell_size, a.t_end, a.steady_tol) for n in a.cases]
    import importlib

    from granjet.atomic import atomic_open
    J = importlib.import_module("swe.jet")  # the module (swe.jet is also the function)
    doc = {"cases": rows, "johnson_gray_2011": JG2011, "machine": _machine(),
           "friction": repr(J.JG2011_FRICTION), "plate": J.JG2011_PLATE, "levels": LEVELS,
           "command": "python -m studies.jg2011 " + " ".join(sys.argv[1:] if argv is None
                                                             else argv)}
    with atomic_open(a.out / "jg2011.json") as f:
        json.dump(doc, f, indent=1, default=lambda o: None if isinstance(o, float)
                  and not np.isfinite(o) else o)
    figure(rows, a.out / "jg2011.png")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
