"""The side-by-side report of a sweep, rebuilt from its saved results without rerunning:

    python studies/report.py RESULTS_DIR [--out RESULTS_DIR/report]
    python studies/report.py --closure CLOSURE_DIR     (studies/closure.py's figures, closure.html)

Reads RESULTS_DIR/cases/*/metrics.json and fields.nc (the per-case results of
studies/phase_diagram.py), RESULTS_DIR/sweep.json (timings) and RESULTS_DIR/amdahl.json (the
Amdahl table of benchmarks/amdahl.py, if present). Writes to the report directory:

  report.html          self-contained (figures embedded as base64 PNG), <= 2 MB: first the
                       headline (the thesis's steady case, studies/headline.py), then the
                       phase diagram, the DPM points side by side, all cases, benchmarks
  phase_diagram.png    teardrop / blunted / no enclosed region in (zeta, H_f), one panel per
                       series (swe: shallow flow on the long plate; dpm; swe_dpm_plate: shallow
                       flow on the DPM's plate and grid), annotated with the region length
  gallery_swe.png      Fr with the Fr = 1 line for every shallow-flow case, laid out as the grid
  topview_<case>.png   per DPM case: h and Fr, with the Fr = 1 lines of DPM (white, solid)
                       and of shallow flow (cyan, dashed) overlaid
  sections_<point>.png cross-sections h(y) at several x (thesis figure 5.14b), DPM solid,
                       shallow flow dashed

This module is the studies' only plotting module.
"""
from __future__ import annotations

import argparse
import base64
import html
import json
import math
import sys
import time
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

from compare.metrics import REGIMES, significant  # noqa: E402
from compare.plots import palette_png, save_png  # noqa: E402
from granjet.atomic import atomic_open  # noqa: E402
from granjet.fields import open_fields  # noqa: E402
from studies import headline  # noqa: E402
from studies import store as S  # noqa: E402

REGIME_COLOURS = {"none": "#bdbdbd", "blunted": "#2c7fb8", "teardrop": "#d95f0e"}
SERIES_TITLES = {"swe": "shallow flow (long plate)", "dpm": "DPM",
                 "swe_dpm_plate": "shallow flow on the DPM plate",
                 "swe_thesis": "shallow flow matched to the thesis-scale DPM",
                 "dpm_thesis": "DPM, thesis scale (reference/thesis-*)"}
PANEL_ORDER = ("swe", "dpm_thesis", "swe_thesis", "dpm", "swe_dpm_plate")

# Reference values, docs/design.md section 2 (thesis steady case, w = 2.5 mm, phi = 0.516;
# Johnson & Gray 2011 experiments). Lengths m, depths m, jump strength m/m.
THESIS_DPM = headline.THESIS_STUDY
JOHNSON_GRAY = {"teardrop length at 26.7 deg": "0.26 m", "blunted length": "0.04-0.10 m",
                "width": "0.06 m", "depth inside": "~1 mm", "depth outside": "~14 mm",
                "flux (5.9)": "Q = 0.29 pi rho sqrt(g) D^(5/2) / m"}
JG_COLUMN = {"length_m": "0.26 (teardrop, 26.7 deg); 0.04-0.10 (blunted)",
             "max_width_m": "0.06", "h_mean_inside_m": "~1 mm", "h_mean_around_m": "~14 mm",
             "shape": "teardrop (steep) / blunted (shallow)"}


# ----------------------------------------------------------------------------- loading
def load_results(results_dir) -> list[dict]:
    """The finished cases' metrics.json records, each with ``dir`` added."""
    recs = []
    for p in sorted(Path(results_dir, "cases").glob("*/metrics.json")):
        r = S.read_metrics(p)
        if r is not None and r.get("status") == "done" and (p.parent / "fields.nc").exists():
            r["dir"] = str(p.parent)
            recs.append(r)
    return recs


def load_failures(results_dir) -> list[dict]:
    """error.json records of cases that failed and have not finished since."""
    out = []
    for p in sorted(Path(results_dir, "cases").glob("*/error.json")):
        r = S.read_metrics(p)
        done = S.read_metrics(p.parent / "metrics.json")
        if r is not None and not (done and done.get("status") == "done"):
            out.append(r)
    return out


def _fields(rec):
    ds = open_fields(Path(rec["dir"]) / "fields.nc")
    return ds.isel(time=-1) if "time" in ds.dims else ds


def _wall(rec) -> float:
    """Wall time of a case [s]; for DPM the simulation's own (summed over resumes) plus the
    coarse-graining, so a case that was only re-coarse-grained still shows its cost."""
    if rec["model"] == "dpm" and rec.get("dpm_summary", {}).get("wall_s") is not None:
        return float(rec["dpm_summary"]["wall_s"]) + float(rec["wall_s"]) - float(rec["run_wall_s"])
    return float(rec["wall_s"])


def _point(rec):
    return (round(float(rec["inclination_deg"]), 3), round(float(rec["fall_height_m"]), 5))


def _fr1(ds):
    """The Fr = 1 lines (an empty list where Fr never crosses 1; any error propagates)."""
    from compare.metrics import froude_contours
    return froude_contours(ds)


# ----------------------------------------------------------------------------- figures
def _save(fig, path: Path, dpi=72) -> Path:
    return save_png(fig, path, dpi)


def _panel_title(series, rs) -> str:
    """A panel's title; DPM panels name their particle diameter, so that the quick scale (d
    doubled) is not read as the thesis's."""
    title = SERIES_TITLES.get(series, series)
    ds = sorted({float(r["particle_diameter_m"]) for r in rs if r.get("particle_diameter_m")})
    if series.startswith("dpm") and ds:
        scale = "thesis scale" if series == "dpm_thesis" else "not the thesis's scale"
        title = (f"{'DPM' if series == 'dpm' else title}\n"
                 f"d = {', '.join(f'{d * 1e3:g}' for d in ds)} mm ({scale})")
    return title


def phase_diagram(recs, path: Path, failed=()) -> Path:
    """Regime in (zeta, H_f) per series; cells coloured by regime, labelled with the length;
    failed cases (``error.json``) marked with a cross."""
    recs = list(recs) + [dict(r, regime="failed") for r in failed]
    series = [s for s in PANEL_ORDER if any(r["series"] == s for r in recs)]
    series += sorted({r["series"] for r in recs} - set(series))
    n = max(1, len(series))
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 4.6), squeeze=False,
                             constrained_layout=True)
    cmap = ListedColormap([REGIME_COLOURS[k] for k in REGIMES])
    for ax, s in zip(axes[0], series, strict=False):
        rs = [r for r in recs if r["series"] == s]
        zs = sorted({_point(r)[0] for r in rs})
        hs = sorted({_point(r)[1] for r in rs})
        grid = np.full((len(hs), len(zs)), np.nan)
        for r in rs:
            z, hf = _point(r)
            if r["regime"] in REGIMES:
                grid[hs.index(hf), zs.index(z)] = REGIMES.index(r["regime"])
        ax.imshow(np.ma.masked_invalid(grid), origin="lower", cmap=cmap, vmin=-0.5,
                  vmax=len(REGIMES) - 0.5, aspect="auto",
                  extent=(-0.5, len(zs) - 0.5, -0.5, len(hs) - 0.5))
        for r in rs:
            z, hf = _point(r)
            if r["regime"] == "failed":
                ax.text(zs.index(z), hs.index(hf), "failed", ha="center", va="center",
                        fontsize=7, color="r")
                continue
            L = r["metrics"].get("length_m")
            txt = r["regime"][0].upper()
            if r["regime"] != "none" and L is not None:
                txt += f"\n{L * 1e3:.0f} mm"
            ax.text(zs.index(z), hs.index(hf), txt, ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(zs)), [f"{z:g}" for z in zs])
        ax.set_yticks(range(len(hs)), [f"{h * 1e3:g}" for h in hs])
        ax.set_xlabel("inclination zeta [deg]")
        ax.set_ylabel("fall height H_f [mm]")
        ax.set_title(_panel_title(s, rs), fontsize=9)
    handles = [plt.Rectangle((0, 0), 1, 1, color=REGIME_COLOURS[k]) for k in REGIMES]
    fig.legend(handles, ["no enclosed region (N)", "blunted (B)", "teardrop (T)"],
               loc="outside lower center", ncol=3)
    return _save(fig, path)


def gallery(recs, path: Path, series="swe") -> Path | None:
    """Fr maps with the Fr = 1 line of every case of a series, laid out as (H_f, zeta)."""
    rs = [r for r in recs if r["series"] == series]
    if not rs:
        return None
    zs = sorted({_point(r)[0] for r in rs})
    hs = sorted({_point(r)[1] for r in rs})
    f0 = _fields(rs[0])
    asp = float(np.ptp(f0.y.values) / max(np.ptp(f0.x.values), 1e-12))
    fig, axes = plt.subplots(len(hs), len(zs), figsize=(2.3 * len(zs), 2.3 * asp * len(hs) + 1),
                             squeeze=False, sharex=True, sharey=True, constrained_layout=True)
    for ax in axes.flat:
        ax.set_axis_off()
    im = None
    for r in rs:
        z, hf = _point(r)
        ax = axes[len(hs) - 1 - hs.index(hf), zs.index(z)]
        ax.set_axis_on()
        f = _fields(r)
        im = ax.pcolormesh(f.x.values, f.y.values, np.ma.masked_invalid(f.Fr.values), vmin=0,
                           vmax=3, cmap="magma", shading="nearest", rasterized=True)
        for ln in _fr1(f):
            ax.plot(ln[:, 0], ln[:, 1], "c-", lw=0.7)
        ax.set_aspect("equal")
        ax.set_title(f"{z:g} deg, {hf * 1e3:g} mm: {r['regime']}", fontsize=7)
        ax.tick_params(labelsize=6)
    if im is not None:
        fig.colorbar(im, ax=axes, shrink=0.6, label="Fr")
    fig.suptitle(f"{SERIES_TITLES.get(series, series)}: Fr and the Fr = 1 line "
                 "(rows: H_f, columns: zeta)")
    return _save(fig, path, dpi=80)


def top_view(rows, path: Path, overlay) -> Path:
    """Rows of (label, Fields, ShockMetrics dict); h and Fr panels; all Fr = 1 lines in
    ``overlay`` = [(label, Fields, style)] drawn on every panel."""
    h_max = max(float(np.nanpercentile(f.h.values, 99)) * 1e3 for _, f, _ in rows
                if np.isfinite(f.h.values).any()) if rows else 1.0
    f0 = rows[0][1]
    asp = float(np.ptp(f0.y.values) / max(np.ptp(f0.x.values), 1e-12))
    fig, axes = plt.subplots(len(rows), 2, figsize=(11, max(2.4, 5.0 * asp) * len(rows) + 0.8),
                             squeeze=False, constrained_layout=True)
    lines = [(lab, _fr1(f), st) for lab, f, st in overlay]
    for k, (lab, f, m) in enumerate(rows):
        for c, (var, scale, vmax, cmap, unit) in enumerate(
                (("h", 1e3, h_max, "viridis", "h [mm]"), ("Fr", 1.0, 3.0, "magma", "Fr"))):
            ax = axes[k, c]
            im = ax.pcolormesh(f.x.values, f.y.values,
                               np.ma.masked_invalid(np.asarray(f[var].values) * scale), vmin=0,
                               vmax=vmax, cmap=cmap, shading="nearest", rasterized=True)
            for olab, lns, st in lines:
                for j, ln in enumerate(lns):
                    ax.plot(ln[:, 0], ln[:, 1], st, lw=1.1, label=f"Fr = 1, {olab}" if j == 0
                            else None)
            if m and m.get("found"):
                ax.plot([m["stagnation_x_m"]], [m["stagnation_y_m"]], "w+", ms=8, mew=2)
            ax.set_xlim(f.x.values[0], f.x.values[-1])
            ax.set_ylim(f.y.values[0], f.y.values[-1])
            ax.set_aspect("equal")
            ax.set_title(f"{lab}: {unit}", fontsize=9)
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            fig.colorbar(im, ax=ax, shrink=0.85)
            if k == 0 and c == 1 and lines:
                ax.legend(fontsize=7, loc="upper right", framealpha=0.6)
    return _save(fig, path)


def sections(items, path: Path, xs) -> Path:
    """h over y at the down-slope positions ``xs`` [m] for each (label, Fields, linestyle)."""
    fig, ax = plt.subplots(figsize=(7.5, 4.2), constrained_layout=True)
    colours = plt.cm.viridis(np.linspace(0, 0.9, len(xs)))
    for lab, f, ls in items:
        x = f.x.values
        for xv, col in zip(xs, colours, strict=True):
            if not (x[0] <= xv <= x[-1]):
                continue
            k = int(np.argmin(np.abs(x - xv)))
            ax.plot(f.y.values, np.asarray(f.h.values[:, k]) * 1e3, ls, color=col,
                    label=f"{lab}, x = {x[k] * 1e3:.0f} mm")
    ax.set_xlabel("y [m]")
    ax.set_ylabel("h [mm]")
    ax.set_title("cross-sections of the flow depth (cf. thesis fig. 5.14b)")
    ax.legend(fontsize=7, ncol=2)
    return _save(fig, path)


# ----------------------------------------------------------------------------- html
def _img(path: Path, alt="") -> str:
    b = base64.b64encode(palette_png(path)).decode()
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{b}">'


def _mm(v, nd=1):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v * 1e3:.{nd}f}"


def _num(v, fmt="{:.3g}"):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else fmt.format(v)


def _table(head, rows) -> str:
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in head)
    b = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>"
                for r in rows)
    return f"<table><tr>{h}</tr>{b}</table>"


QUANTITIES = (("regime", "regime (geometric)", None),
              ("regime_jg", "regime (J&G criticality)", None),
              ("stagnation_x_m", "stagnation x [mm]", 1e3),
              ("length_m", "length to the lowest point [mm]", 1e3),
              ("max_width_m", "max width between the jumps [mm]", 1e3),
              ("h_min_m", "min depth [mm]", 1e3),
              ("h_mean_inside_m", "mean depth inside [mm]", 1e3),
              ("h_mean_around_m", "mean depth around [mm]", 1e3),
              ("h_mean_box_m", "mean depth, steady box [mm]", 1e3),
              ("jump_ratio", "jump depth ratio", 1.0),
              ("jump_height_m", "jump height [mm]", 1e3),
              ("jump_gradient", "jump strength |dh/dy| [mm/m]", 1e3),
              ("inflow_particles_per_s", "inflow [particles/s]", 1.0))


def _value(rec, key):
    """(value, half-width or None) of a quantity of a record."""
    if rec is None:
        return None, None
    if key in ("regime", "regime_jg", "inflow_particles_per_s"):
        return rec.get(key), None
    err = ((rec.get("errors") or {}).get(key) or {}).get("half_width")
    return rec["metrics"].get(key), err


def _fmt(v, e, scale):
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    return _num(v * scale) + ("" if e is None else f" ± {_num(e * scale)}")


def comparison_table(point, by_series) -> str:
    th = THESIS_DPM.get(point, {})
    cols = [(s, SERIES_TITLES[s]) for s in ("swe", "swe_dpm_plate", "dpm") if by_series.get(s)]
    rows = []
    for key, label, scale in QUANTITIES:
        row = [label]
        vals = {}
        for s, _ in cols:
            v, e = _value(by_series.get(s), key)
            vals[s] = {"mean": v, "half_width": e} if isinstance(v, float) else None
            row.append(_fmt(v, e, scale or 1.0))
        sig = significant(vals.get("dpm"), vals.get("swe_dpm_plate"))
        row.append({True: "significant", False: "no", None: "-"}[sig])
        tv = th.get(key)
        row.append("-" if tv is None else tv if isinstance(tv, str)
                   else _num(tv * (scale or 1), "{:.3g}"))
        row.append(JG_COLUMN.get("shape" if key == "regime" else key, "-"))
        rows.append(row)
    return _table(["quantity"] + [t for _, t in cols] + [
        "DPM vs shallow flow (DPM plate): beyond both error bars?",
        "thesis DPM (Fransen 2012)", "experiment (Johnson & Gray 2011)"], rows)


def amdahl_section(path: Path) -> str:
    if not path.exists():
        return ("<p>No <code>amdahl.json</code> in the results directory. Produce it with "
                "<code>python studies/phase_diagram.py --amdahl</code> or "
                f"<code>python benchmarks/amdahl.py --json {html.escape(str(path))}</code>.</p>")
    a = json.loads(path.read_text())
    loop1 = float(a["loop_s"]["1"] if "1" in a["loop_s"] else a["loop_s"][1])
    rows = [[k, f"{v:.3f}", f"{100 * v / loop1:.1f} %"] for k, v in a["phases_s"].items()]
    t1 = _table(["phase (1 thread)", "seconds", "share"], rows)
    pred = a["predicted"]
    rows2 = [["1", "1.00", "1.00"]] + [[str(S), f"{float(v):.2f}",
                                        f"{a['measured_2']:.2f}" if str(S) == "2" else "-"]
                                       for S, v in pred.items()]
    t2 = _table(["threads", "Amdahl-predicted speedup", "measured"], rows2)
    return (f"<p>Chute benchmark, {a['steps']} steps; 1-thread loop {loop1:.3f} s, "
            f"2-thread loop {float(a['loop_s'].get('2', a['loop_s'].get(2))):.3f} s. "
            f"Parallel proportion P = {a['P']:.4f}; Karp-Flatt serial fraction from the "
            f"measured 2-thread speedup {a['karp_flatt']:.4f} (thesis eq. 6.1).</p>{t1}{t2}")


CSS = """body{font-family:sans-serif;max-width:1250px;margin:auto;padding:1em;color:#222}
table{border-collapse:collapse;margin:0.6em 0;font-size:0.85em}
td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}th{background:#eee}
td:first-child,th:first-child{text-align:left}img{max-width:100%}
h2{border-bottom:1px solid #ccc;margin-top:1.6em}code{background:#f4f4f4}
.note{color:#555;font-size:0.9em}"""


REGIME_NOTE = ("<p class=note>Regime rule (<code>compare.metrics.regime</code>): the "
               "supercritical region met down-slope of the stagnation point is <i>enclosed</i> "
               "when the Fr = 1 line closes down-slope of it (touching neither the plate's edge "
               "nor dry cells there); then <i>teardrop</i> when its width at 90 % of its extent "
               "is below half its maximum width, else <i>blunted</i>; otherwise <i>no enclosed "
               "region</i>. Beside it (tables) Johnson &amp; Gray's class from the criticality "
               "of the flow around the shock. Labels: length from the stagnation point to the "
               "lowest point on the centreline (thesis 5.7.1).</p>")


def _phase_section(recs, failed, out, study=()) -> list:
    thesis = headline.study_records(study)
    parts = ["<h2>Phase diagram</h2>"
             + _img(phase_diagram(thesis + list(recs), out / "phase_diagram.png", failed),
                    "phase diagram")
             + REGIME_NOTE]
    if failed:
        parts.append("<p><b>Failed cases</b> (marked 'failed' above; rerun the sweep to retry "
                     "them):</p>" + _table(["case", "error"], [[f["case_id"], f["error"][:300]]
                                                             for f in failed]))
    g = gallery(recs, out / "gallery_swe.png")
    if g:
        parts.append(_img(g, "gallery"))
    return parts


def _metrics_section(by_point) -> list:
    parts = ["<h2>Metrics beside the thesis and the experiments</h2>"
             "<p class=note>Thesis DPM numbers: Fransen (2012), steady case, d = 0.6 mm, "
             "w = 2.5 mm, phi = 0.516. Johnson &amp; Gray (2011) experiments: teardrop length "
             "0.26 m at 26.7 deg, blunted 0.04-0.10 m, width 0.06 m, depth ~1 mm inside and "
             "~14 mm outside. Our DPM runs at the preset's scale (see each case's particle "
             "diameter below), not the thesis's. Error bars: DPM, 95 % t-interval over "
             "independent time windows; shallow flow on the DPM plate, grid convergence "
             "|m(dx) - m(2 dx)|.</p>"]
    pts = [p for p in by_point if p in THESIS_DPM or "dpm" in by_point[p]]
    for p in sorted(pts):
        parts.append(f"<h3>zeta = {p[0]:g} deg, H_f = {p[1] * 1e3:g} mm</h3>"
                     + comparison_table(p, by_point[p]))
    return parts


def _cross_section_xs(m, x, cap=None):
    if m and m.get("found") and m.get("x_end_m") and m["x_end_m"] > m["stagnation_x_m"]:
        span = m["x_end_m"] - m["stagnation_x_m"]
        return m["stagnation_x_m"] + np.array([0.25, 0.5, 0.75, 1.0]) * min(span, cap or span)
    return np.linspace(x[0] + 0.3 * np.ptp(x), x[-1] - 0.1 * np.ptp(x), 4)


def _dpm_point(p, bs, out) -> list:
    dd = bs["dpm"]
    fd = _fields(dd)
    rows, overlay = [("DPM", fd, dd["metrics"])], [("DPM", fd, "w-")]
    for s in ("swe_dpm_plate", "swe"):
        if s in bs:
            fs = _fields(bs[s])
            rows.append((SERIES_TITLES[s], fs, bs[s]["metrics"]))
            overlay.append((SERIES_TITLES[s], fs, "c--" if s == "swe_dpm_plate" else "y:"))
            break
    tv = top_view(rows, out / f"topview_{dd['case_id']}.png", overlay)
    cg = dd["cg"]
    note = (f"<p class=note>DPM: d = {dd.get('particle_diameter_m', float('nan')) * 1e3:.2f} mm, "
            f"time average over {cg['time_window_s'][0]:.2f}-{cg['time_window_s'][1]:.2f} s "
            f"({cg['n_snapshots']} snapshots, {cg.get('n_windows', 1)} windows), CG width "
            f"{cg['width_m'] * 1e3:.1f} mm on {cg['dx_m'] * 1e3:.1f} mm cells, phi "
            f"{dd['phi']:.3f} ({html.escape(str(dd['phi_source'])[:60])}); plate flow: "
            f"{html.escape(str(cg.get('plate_flow_rule', '')))}; steady-state error (5.12, "
            f"cells with >= {cg.get('min_count_5_13', '?')} particles) median "
            f"{_num(dd.get('h_err_median_pct'))} %; inflow "
            f"{_num(dd.get('inflow_particles_per_s'), '{:.0f}')} particles/s.</p>")
    items = [("DPM", fd, "-")] + [(SERIES_TITLES[s], _fields(bs[s]), "--")
                                  for s in ("swe_dpm_plate",) if s in bs]
    sc = sections(items, out / f"sections_{dd['case_id']}.png",
                  _cross_section_xs(dd["metrics"], fd.x.values))
    return [f"<h3>zeta = {p[0]:g} deg, H_f = {p[1] * 1e3:g} mm</h3>", _img(tv), note, _img(sc)]


def _side_by_side_section(by_point, out) -> list:
    parts = ["<h2>Top views: h and Fr, Fr = 1 lines of both models</h2>"]
    for p in sorted(by_point):
        if "dpm" in by_point[p]:
            parts += _dpm_point(p, by_point[p], out)
    for p in sorted(by_point):  # shallow-flow cross-sections at the thesis's points
        bs = by_point[p]
        if p not in THESIS_DPM or "swe" not in bs:
            continue
        fs = _fields(bs["swe"])
        sc = sections([(f"swe {p[0]:g} deg {p[1] * 1e3:g} mm", fs, "-")],
                      out / f"sections_{bs['swe']['case_id']}.png",
                      _cross_section_xs(bs["swe"]["metrics"], fs.x.values, cap=0.3))
        parts.append(f"<h3>shallow flow, zeta = {p[0]:g} deg, H_f = {p[1] * 1e3:g} mm: "
                     f"cross-sections</h3>" + _img(sc))
    return parts


def _cases_section(recs) -> list:
    rows = []
    for r in sorted(recs, key=lambda r: (r["series"], _point(r))):
        m = r["metrics"]
        rows.append([r["case_id"], r["series"], f"{r['inclination_deg']:g}",
                     f"{r['fall_height_m'] * 1e3:g}", r["regime"], r.get("regime_jg", "-"),
                     _mm(m.get("length_m")), _mm(m.get("max_width_m")),
                     _mm(m.get("h_min_m"), 2), _mm(m.get("h_mean_inside_m"), 2),
                     _mm(m.get("h_mean_around_m"), 2), _num(m.get("jump_ratio"), "{:.2f}"),
                     _num(m.get("end_width_ratio"), "{:.2f}"),
                     _num(r.get("steady_time_s"), "{:.1f}") if r["model"] == "swe" else "-",
                     f"{_wall(r):.0f}"])
    return ["<h2>All cases</h2>" + _table(
        ["case", "series", "zeta [deg]", "H_f [mm]", "regime", "regime (J&G)", "length [mm]",
         "width [mm]", "min depth [mm]", "h inside [mm]", "h around [mm]", "jump ratio",
         "end-width ratio", "steady at [s]", "wall [s]"], rows) +
        "<p class=note>The metrics Dataset over (series, zeta, H_f, D), with each metric's "
        "error half-width as <code>&lt;name&gt;_err</code>: <code>metrics.nc</code> in the "
        "results directory.</p>"]


def _benchmark_section(recs, sweep, results_dir) -> list:
    parts = ["<h2>Benchmarks</h2>"]
    if sweep:
        parts.append(f"<p>Sweep: {len(sweep.get('done', []))} cases run, "
                     f"{len(sweep.get('skipped', []))} skipped (finished earlier), "
                     f"{len(sweep.get('failed', {}))} failed, on "
                     f"{html.escape(str(sweep.get('scheduler')))} with {sweep.get('workers')} "
                     "workers; sweep wall time "
                     f"{sweep.get('sweep_wall_s', float('nan')):.0f} s.</p>")
    wrows = []
    for s in ("swe", "swe_dpm_plate", "swe_thesis", "dpm"):
        rs = [r for r in recs if r["series"] == s]
        if not rs:
            continue
        w = [_wall(r) for r in rs]
        if s == "dpm":
            extra = "; ".join(f"{_num(r['dpm_summary'].get('free_particle_steps_per_s'))} "
                              "free particle-steps/s" for r in rs)
        else:
            extra = (f"{_num(np.median([r.get('cell_updates_per_s', np.nan) for r in rs]))} "
                     "cell-updates/s (median)")
        wrows.append([SERIES_TITLES.get(s, s), len(rs), f"{sum(w):.0f}", f"{np.median(w):.0f}",
                      f"{max(w):.0f}", extra])
    parts.append(_table(["series", "cases", "total case wall [s]", "median [s]", "max [s]",
                         "throughput (one thread)"], wrows))
    parts.append("<h3>Amdahl profile of the DPM solver (benchmarks/amdahl.py)</h3>"
                 + amdahl_section(results_dir / "amdahl.json"))
    return parts


PREDICTION_DIR = headline.ROOT / "reference" / "prediction"
"""The committed predictions of the DPM cases by each shallow-flow variant (granjet predict)."""


def prediction_section(pred_dir=PREDICTION_DIR) -> list:
    """Each DPM case beside its matched shallow flow for every model variant, scored against
    the fixed criteria (studies.predict), with the centreline and cross-section overlays."""
    pred_dir = Path(pred_dir)
    path = pred_dir / "predictions.json"
    if not path.is_file():
        return [f"<h2>Does the shallow flow predict the particles?</h2><p class=note>No "
                f"predictions in <code>{html.escape(str(pred_dir))}</code> "
                "(<code>granjet predict</code> writes them).</p>"]
    res = json.loads(path.read_text())
    from studies.predict import SCORED
    crit = res["criteria"]
    head = (["case", "variant", "regime (swe / dpm)"]
            + [f"{k[:-2]} [mm] swe / dpm" for k in SCORED] + ["centreline L1", "all"])
    rows = []
    for cname, c in res["cases"].items():
        for vname, v in c["variants"].items():
            sc = v["score"]
            cells = []
            for k in SCORED:
                r = sc[k]
                nd = 2 if k.startswith("h_") else 1      # depths to 0.01 mm
                a = "-" if r["swe"] is None else f"{r['swe'] * 1e3:.{nd}f}"
                b = "-" if r["dpm"] is None else f"{r['dpm'] * 1e3:.{nd}f}"
                hw = "" if r.get("dpm_half_width") is None else \
                    f" &plusmn; {r['dpm_half_width'] * 1e3:.{nd}f}"
                mark = ("n/a" if r["pass"] is None else
                        "&#10003;" if r["pass"] else "&#10007;")
                cells.append(f"{a} / {b}{hw} {mark}")
            l1 = sc["centreline_l1"]
            cells.append(f"{l1['value']:.2f} {'&#10003;' if l1['pass'] else '&#10007;'}"
                         if l1["value"] is not None and math.isfinite(l1["value"]) else "-")
            rows.append([html.escape(cname), html.escape(vname),
                         f"{html.escape(v['regime'])} / {html.escape(c['dpm_regime'])} "
                         f"{'&#10003;' if sc['regime']['pass'] else '&#10007;'}"]
                        + cells + ["<b>yes</b>" if sc["all"] else "no"])
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    b = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    parts = ["<h2>Does the shallow flow predict the particles?</h2>",
             f"<p>Each DPM case beside the matched shallow flow of each model variant, measured "
             f"with the same functions (the stagnation point: the foot of the neutral "
             f"streamline). A metric passes within {crit['rel_tol']:.0%} of the particles' value "
             f"or {crit['err_factor']:g} of their 95 % half-widths, whichever is wider; the "
             f"regime must agree; the centreline depth within {crit['profile_l1_tol']:.0%} (L1) "
             "outside the jet's footprint. Variants: <code>jg-illustrative</code> (Johnson &amp; "
             "Gray's inviscid impact, the hand-picked friction), <code>jg-calibrated</code> "
             "(inviscid impact, the friction calibrated on DPM chute flows), "
             "<code>dissipative</code> (the impact with Coulomb friction on the jet's normal "
             "momentum, calibrated friction), <code>dissipative-illustrative</code> (the same "
             "impact, the hand-picked friction), <code>dissipative-thin</code> (the same impact, "
             "the law refitted to the quick 26.7 deg jet's thin sheet), "
             "<code>dissipative-thin-landing</code> (the same, the sheet supplied where the "
             "particles' column joins the layer); the calibrated laws are "
             "made of each case's own particles (docs/swe.md sections 7-8). n/a: neither model "
             "has an enclosed region.</p>",
             f"<table><tr>{h}</tr>{b}</table>"]
    for cname in res["cases"]:
        png = pred_dir / f"{cname}_centreline.png"
        if png.is_file():
            parts.append(f"<h3>{html.escape(cname)}: centreline and widest cross-section</h3>"
                         + _img(png, f"{cname} centreline"))
    return parts


def build_report(results_dir, out_dir=None, reference_dir=None) -> Path:
    """Build RESULTS_DIR/report/report.html and its PNGs from the saved results.

    reference_dir: the thesis-steady DPM reference (default studies.headline.REFERENCE_DIR).
    """
    results_dir = Path(results_dir)
    out = Path(out_dir) if out_dir else results_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    recs = load_results(results_dir)
    if not recs:
        raise ValueError(f"results_dir = {str(results_dir)!r} holds no finished case "
                         "(cases/*/metrics.json)")
    sweep = S.read_metrics(results_dir / "sweep.json") or {}
    reference_dir = reference_dir or headline.REFERENCE_DIR
    study = headline.load_study(headline.thesis_references(Path(reference_dir).parent))
    by_point: dict = {}
    for r in recs:
        by_point.setdefault(_point(r), {})[r["series"]] = r
    parts = [f"<h1>granjet: granular jet on an inclined plane, phase diagram and model "
             f"comparison</h1><p class=note>results: <code>{html.escape(str(results_dir))}</code>;"
             f" {len(recs)} finished cases; preset "
             f"<code>{html.escape(str(sweep.get('preset', '?')))}"
             f"</code>; built {html.escape(time.strftime('%F %T'))}.</p>",
             headline.section(recs, reference_dir, study)]
    parts += prediction_section()
    parts += _phase_section(recs, load_failures(results_dir), out, study)
    parts += _metrics_section(by_point)
    parts += _side_by_side_section(by_point, out)
    parts += _cases_section(recs)
    parts += _benchmark_section(recs, sweep, results_dir)
    doc = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>granjet report</title>"
           f"<style>{CSS}</style></head><body>" + "\n".join(parts) + "</body></html>")
    path = out / "report.html"
    with atomic_open(path) as fh:
        fh.write(doc)
    return path


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="granjet report", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  granjet report results/default\n"
               "  granjet report results/closure-quick --closure")
    ap.add_argument("results_dir", type=Path,
                    help="a sweep's results folder (granjet study --out), or with --closure a "
                         "closure run's folder")
    ap.add_argument("--out", type=Path, default=None, help="report directory "
                                                           "(default RESULTS_DIR/report)")
    ap.add_argument("--closure", action="store_true", help="RESULTS_DIR is a closure run "
                    "(granjet closure --out DIR): rebuild its figures and closure.html "
                    "(default: a sweep's report)")
    return ap


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    try:
        p = build_closure_report(a.results_dir) if a.closure else build_report(a.results_dir,
                                                                              a.out)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"report -> {p}")
    return 0



# ----------------------------------------------------------------------------- closure
STATE_STYLE = {"arrested": ("x", "#636363"), "steady": ("o", "#2c7fb8"),
               "accelerating": ("^", "#d95f0e"), "unsteady": ("s", "#984ea3")}


def closure_figures(cal: dict, details: dict, out: Path) -> dict:
    """The closure's figures (studies/closure.py): h_stop curve with the points, the
    Fr(h/h_stop) collapse with the fit, phi and K against zeta. Returns {name: path}."""
    from studies import closure_fit as F

    out = Path(out)
    p = cal["params"]
    d = p["d_m"]
    recs = details["records"]
    paths = {}
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for st, (mk, col) in STATE_STYLE.items():
        sel = [r for r in recs if r["state"] == st]
        if sel:
            style = ({"facecolors": "none", "edgecolors": col} if mk in "os"
                     else {"color": col})        # x and ^: one colour; o and s hollow
            ax.scatter([r["zeta_deg"] for r in sel], [r["h_m"] / d for r in sel], marker=mk,
                       label=st, **style)
    zs = np.linspace(p["delta1_deg"] + 0.3, max(r["zeta_deg"] for r in recs) + 1, 200)
    ax.plot(zs, F.h_stop(zs, p["delta1_deg"], p["delta2_deg"], p["A"], d) / d, "k-",
            label="h_stop fit")
    for b in details["brackets"]:
        ax.plot([b["zeta_deg"]] * 2, [b["h_lo_m"] / d, b["h_hi_m"] / d], "k:", lw=1)
    h0 = details.get("h_stop_froude") or []
    if h0:
        ax.scatter([q["zeta_deg"] for q in h0], [q["h_m"] / d for q in h0], marker="*",
                   c="#31a354", label="Fr -> 0 of each inclination's steady flows")
    ax.set_ylim(0, 1.15 * max(r["h_m"] / d for r in recs))
    ax.set_xlabel("zeta [deg]")
    ax.set_ylabel("h / d")
    ax.legend(fontsize=8)
    ax.set_title("arrested / flowing boundary and h_stop(zeta)", fontsize=9)
    fig.tight_layout()
    paths["h_stop"] = _save(fig, out / "closure_hstop.png", dpi=90)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    steady = [r for r in recs if r["state"] == "steady"]
    zr = (min((r["zeta_deg"] for r in steady), default=0.0),
          max((r["zeta_deg"] for r in steady), default=1.0))
    out_of_fit = set(details.get("unbalanced_excluded") or ())

    def kind(r):
        if r["held_out"]:
            return "held"
        return "unbalanced" if r.get("point_id") in out_of_fit else "fit"

    for k, mk, lab in (("fit", "o", "fit points"), ("held", "s", "held out"),
                       ("unbalanced", "X", "left out: basal friction != tan zeta")):
        sel = [r for r in steady if kind(r) == k]
        if sel:
            x = [r["h_m"] / float(F.h_stop(r["zeta_deg"], p["delta1_deg"], p["delta2_deg"],
                                           p["A"], d)) for r in sel]
            sc = ax.scatter(x, [r["Fr"] for r in sel], c=[r["zeta_deg"] for r in sel],
                            marker=mk, cmap="viridis", label=lab, edgecolors="k",
                            vmin=zr[0], vmax=zr[1])
    if steady:
        fig.colorbar(sc, ax=ax, label="zeta [deg]")
        xs = np.linspace(0, ax.get_xlim()[1], 50)
        ax.plot(xs, p["beta"] * xs - p["gamma"], "k-",
                label=f"Fr = {p['beta']:.3g} h/h_stop - ({p['gamma']:.3g})")
    ax.set_xlabel("h / h_stop")
    ax.set_ylabel("Fr")
    ax.legend(fontsize=8)
    ax.set_title("Pouliquen scaling with Weinhart's offset", fontsize=9)
    fig.tight_layout()
    paths["froude"] = _save(fig, out / "closure_froude.png", dpi=90)
    fig, axs = plt.subplots(1, 2, figsize=(8, 3.4))
    for ax, key, c0, c1 in ((axs[0], "phi", "phi_c0", "phi_c1_per_deg"),
                            (axs[1], "K", "K_c0", "K_c1_per_deg")):
        if steady:
            sc2 = ax.scatter([r["zeta_deg"] for r in steady], [r[key] for r in steady],
                             c=[r["h_m"] / d for r in steady], cmap="magma", edgecolors="k")
            fig.colorbar(sc2, ax=ax, label="h / d")
            zz = np.array([min(r["zeta_deg"] for r in steady), max(r["zeta_deg"] for r in steady)])
            if math.isfinite(p[c1]):
                ax.plot(zz, p[c0] + p[c1] * zz, "k-", label="linear fit")
                ax.legend(fontsize=8)
        ax.set_xlabel("zeta [deg]")
        ax.set_ylabel(key)
    axs[0].set_title("mean volume fraction", fontsize=9)
    axs[1].set_title("K = sigma_xx / sigma_zz", fontsize=9)
    fig.tight_layout()
    paths["phi_K"] = _save(fig, out / "closure_phi_K.png", dpi=90)
    return paths


def closure_section(cal: dict, details: dict, paths: dict) -> str:
    """HTML of the closure: parameters with uncertainties, held-out table, figures."""
    p, u = cal["params"], cal["uncertainty"]
    rows = [(k, _num(p[k], "{:.4g}"), _num(u.get(k), "{:.2g}"))
            for k in ("delta1_deg", "delta2_deg", "A", "beta", "gamma", "phi_c0",
                      "phi_c1_per_deg", "K_c0", "K_c1_per_deg")]
    val = [(f"{v['zeta_deg']:g}", _mm(v["h_m"], 2), _num(v["u_dpm_m_s"], "{:.4f}"),
            _num(v["u_pred_m_s"], "{:.4f}"),
            _num(100 * (v["u_pred_m_s"] / v["u_dpm_m_s"] - 1), "{:+.1f}"))
           for v in cal["validation"]]
    parts = ["<h2>Closure from particles (steady chute flows)</h2>",
             "<p class=note>Weinhart et al. (2012)'s form: h_stop = A d (tan d2 - tan zeta) / "
             "(tan zeta - tan d1), Fr = beta h / h_stop - gamma (studies/closure.py, "
             "docs/closure.md).</p>",
             _table(("parameter", "value", "std. error"), rows),
             "<h3>Held-out points</h3>",
             _table(("zeta [deg]", "h [mm]", "u DPM [m/s]", "u law [m/s]", "error [%]"), val)]
    parts += [_img(paths[k], k) for k in ("h_stop", "froude", "phi_K") if k in paths]
    return "\n".join(parts)


def build_closure_report(closure_dir) -> Path:
    """closure_*.png and closure.html of a closure run (DIR/closure.json, closure_details.json)."""
    closure_dir = Path(closure_dir)
    cal = S.read_metrics(closure_dir / "closure.json")
    details = S.read_metrics(closure_dir / "closure_details.json")
    if cal is None or details is None:
        raise ValueError(f"closure_dir = {str(closure_dir)!r} lacks closure.json or "
                         "closure_details.json (python studies/closure.py --out DIR)")
    paths = closure_figures(cal, details, closure_dir)
    doc = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>granjet closure</title>"
           f"<style>{CSS}</style></head><body>" + closure_section(cal, details, paths)
           + "</body></html>")
    path = closure_dir / "closure.html"
    with atomic_open(path) as fh:
        fh.write(doc)
    return path


if __name__ == "__main__":
    raise SystemExit(main())
