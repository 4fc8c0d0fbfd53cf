"""The report's headline: the thesis's steady case (Fransen 2012, zeta = 26.7 deg, H_f = 50 mm,
D = 15 mm, d = 0.6 mm), three columns, each value with its uncertainty.

* DPM: ``reference/thesis-steady/`` (``fields.nc`` in the Fields schema, model dpm, and
  ``metrics.json`` with ``inflow_particles_per_s``, ``phi``, ...), measured again here with
  compare.metrics so that both models go through the same functions. Error bars: a 95 %
  t-interval over the snapshots/windows of ``fields.nc`` when it has a ``time`` axis of two or
  more (compare.metrics.spread), else none.
* shallow flow with matched inputs: the sweep's ``swe_thesis`` case (``SweCase.matched_to``,
  built by ``swe.jet.from_dpm`` from the same folder), with its grid-convergence spread.
* the thesis's own numbers (docs/design.md section 2).

A difference is marked significant only when it exceeds both models' uncertainties
(compare.metrics.significant).
"""
from __future__ import annotations

import html
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REFERENCE_DIR = ROOT / "reference" / "thesis-steady"
"""Where the lead's thesis-scale DPM run lives (relative to the repository root)."""
REFERENCE_ROOT = ROOT / "reference"
"""Where every thesis-scale DPM reduction lives: ``reference/thesis-*/``."""

THESIS = {"inflow_particles_per_s": 95_500, "phi": 0.516, "stagnation_x_m": 0.03,
          "length_m": 0.03, "max_width_m": 0.036, "h_min_m": 0.86e-3, "lowest_x_m": 0.0595,
          "h_mean_inside_m": 1.95e-3, "h_mean_box_m": 3.52e-3, "jump_gradient": 0.200}
"""Fransen (2012) steady case: inflow 95,500 particles/s, phi 0.516, stagnation x = 0.03 m,
length 0.03 m, width 0.036 m, min depth 0.86 mm at x = 0.0595 m, mean depth 1.95 mm inside and
3.52 mm in the steady box, jump strength 200 mm/m."""

THESIS_STUDY = {
    (26.7, 0.05): dict(THESIS, regime="blunted"),
    (23.0, 0.05): {"regime": "blunted", "phi": 0.516, "length_m": 0.01, "h_min_m": 1.42e-3,
                   "max_width_m": 0.027},
    (29.0, 0.05): {"regime": "blunted", "phi": 0.461, "length_m": 0.05, "h_min_m": 0.68e-3,
                   "max_width_m": 0.045},
    (26.7, 0.075): {"regime": "blunted", "phi": 0.50, "length_m": 0.06, "lowest_x_m": 0.091},
    (25.4, 0.43): {"regime": "teardrop", "phi": 0.516, "stagnation_x_m": -0.095,
                   "length_m": 0.12, "h_min_m": 0.17e-3, "lowest_x_m": 0.026,
                   "jump_gradient": 0.350},
}
"""The thesis's DPM parameter study by (zeta [deg], H_f [m]) (Fransen 2012, §5.7-5.9): every
steady case blunted; lengths, minimum depths, widths (0.027 m at 23 deg up to 0.045 m at 29),
typical volume fractions, and at H_f = 75 mm the lowest point at x = 0.091 m; the highly
kinetic case (§5.9, 25.4 deg, H_f = 0.43 m, D = 17 mm, not steady, fields at t = 2.97 s) a
teardrop from its stagnation point at x = -0.095 m to its lowest point, 0.17 mm deep, at
x = 0.026 m, with phi 0.516 given (not measured) and a jump strength of 350 mm/m."""

STUDY_ROWS = (("stagnation_x_m", "stagnation point x [mm]", 1e3, "{:.1f}"),
              ("length_m", "length [mm]", 1e3, "{:.1f}"),
              ("max_width_m", "max width [mm]", 1e3, "{:.1f}"),
              ("h_min_m", "min depth [mm]", 1e3, "{:.2f}"),
              ("lowest_x_m", "lowest point x [mm]", 1e3, "{:.1f}"),
              ("h_mean_box_m", "steady-box depth [mm]", 1e3, "{:.2f}"),
              ("phi", "phi", 1.0, "{:.3f}"))

ROWS = (("inflow_particles_per_s", "inflow [particles/s]", 1.0, "{:.0f}"),
        ("phi", "typical volume fraction phi", 1.0, "{:.3f}"),
        ("stagnation_x_m", "stagnation point x [mm]", 1e3, "{:.1f}"),
        ("length_m", "length, stagnation to lowest point (5.7.1) [mm]", 1e3, "{:.1f}"),
        ("max_width_m", "max width between the depth jumps [mm]", 1e3, "{:.1f}"),
        ("h_min_m", "min depth [mm]", 1e3, "{:.2f}"),
        ("lowest_x_m", "lowest point x [mm]", 1e3, "{:.1f}"),
        ("h_mean_inside_m", "mean depth inside [mm]", 1e3, "{:.2f}"),
        ("h_mean_box_m", "mean depth, steady box 0.10-0.15 x 0.05-0.10 m [mm]", 1e3, "{:.2f}"),
        ("jump_ratio", "jump depth ratio h2/h1", 1.0, "{:.2f}"),
        ("jump_height_m", "jump height h2 - h1 [mm]", 1e3, "{:.2f}"),
        ("jump_gradient", "jump strength max |dh/dy| (grid dependent) [mm/m]", 1e3, "{:.0f}"))


def thesis_references(root=REFERENCE_ROOT) -> list[dict]:
    """The thesis-scale DPM reductions (``thesis-*`` folders of ``root`` holding fields.nc and
    config.toml), by (zeta, H_f): name, dir, inclination_deg, fall_height_m,
    nozzle_diameter_m, particle_diameter_m, read from each folder's config.toml (light: no
    model import)."""
    import tomllib

    out = []
    for p in Path(root).glob("thesis-*"):
        if not ((p / "fields.nc").is_file() and (p / "config.toml").is_file()):
            continue
        cfg = tomllib.loads((p / "config.toml").read_text())
        out.append({"name": p.name, "dir": p,
                    "inclination_deg": float(cfg["domain"]["inclination_deg"]),
                    "fall_height_m": float(cfg["funnel"]["fall_height"]),
                    "nozzle_diameter_m": float(cfg["funnel"]["outlet_diameter"]),
                    "particle_diameter_m": float(cfg["species"]["diameter"])})
    return sorted(out, key=lambda r: (r["fall_height_m"], r["inclination_deg"], r["name"]))


def load_reference(path=REFERENCE_DIR) -> dict | None:
    """The reference DPM case measured with compare.metrics, or None when it is missing:
    ``{"metrics": ShockMetrics dict, "errors": spread or None, "extra": metrics.json}``."""
    from compare.metrics import regime, shock_metrics, spread
    from granjet.fields import open_fields

    path = Path(path)
    if not (path / "fields.nc").is_file():
        return None
    ds = open_fields(path / "fields.nc")
    extra = {}
    if (path / "metrics.json").is_file():
        extra = json.loads((path / "metrics.json").read_text())
    run = {}
    if (path / "run.json").is_file():
        run = json.loads((path / "run.json").read_text())
    m = shock_metrics(ds)[0]
    reg = regime(ds, m)
    errors = None
    if "time" in ds["h"].dims and ds.sizes["time"] >= 2:
        wins = [shock_metrics(ds.isel(time=k))[0] for k in range(ds.sizes["time"])]
        errors = spread(wins)
    elif extra.get("spread"):
        errors = extra["spread"]     # the windows' spread as compare's CLI measured it
    return {"metrics": m.to_dict(), "errors": errors, "extra": extra, "run": run,
            "dir": str(path), "regime": reg["regime"]}


def matched_swe(recs, reference_dir):
    """The sweep's ``swe_thesis`` record matched to ``reference_dir`` (by folder name, so a
    results folder read from another clone still finds it), or None. A record that does not
    say what it was matched to is taken as the thesis-steady one (older results)."""
    name = Path(reference_dir).name
    for r in recs:
        if r.get("series") != "swe_thesis":
            continue
        run_dir = (r.get("matched_to") or {}).get("run_dir")
        if (Path(run_dir).name == name if run_dir else name == REFERENCE_DIR.name):
            return r
    return None


def _ref_label(ref) -> str:
    return (f"{html.escape(ref['name'])} (zeta = {ref['inclination_deg']:g} deg, "
            f"H_f = {ref['fall_height_m'] * 1e3:g} mm)")


def load_study(refs) -> list[tuple[dict, dict]]:
    """Each of :func:`thesis_references`' folders with its :func:`load_reference` record,
    measured once for the report's table and phase diagram."""
    return [(ref, load_reference(ref["dir"])) for ref in refs]


def study_table(recs, study) -> str:
    """Every thesis-scale DPM reference (``study``: :func:`load_study`) beside its matched
    shallow flow and the thesis's own numbers (HTML): regime, then each STUDY_ROWS metric as
    DPM (95 % interval) / shallow flow / thesis, with the significance verdict of
    compare.metrics.significant."""
    from compare.metrics import significant

    head = ["case", "run", "regime: DPM / shallow flow / thesis"] + [
        f"{label}: DPM / shallow flow / thesis" for _, label, _, _ in STUDY_ROWS]
    rows = []
    for ref, dpm in study:
        swe = matched_swe(recs, ref["dir"])
        th = THESIS_STUDY.get((round(ref["inclination_deg"], 3),
                               round(ref["fall_height_m"], 5)), {})
        run = dpm["run"]
        state = (f"{run.get('simulated_s', float('nan')):.2f} s"
                 + ("" if run.get("complete") else ", <b>interim</b>")
                 + (f", {run['wall_s']:.0f} s wall" if run.get("wall_s") is not None else "")
                 + (f" on {run['threads']} threads" if run.get("threads") else ""))
        cells = [_ref_label(ref), state,
                 f"{dpm['regime']} / {swe['regime'] if swe else '-'} / {th.get('regime', '-')}"]
        for key, _, scale, fmt in STUDY_ROWS:
            dt, dv = _cell(dpm, key, scale, fmt)
            st, sv = _cell(swe, key, scale, fmt)
            t = th.get(key)
            sig = significant(dv, sv)
            mark = {True: " <b>*</b>", False: "", None: ""}[sig]
            cells.append(f"{dt} / {st} / {'-' if t is None else fmt.format(t * scale)}{mark}")
        rows.append(cells)
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    b = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{b}</table>"


def study_records(study) -> list[dict]:
    """The thesis-scale DPM references (``study``: :func:`load_study`) as phase-diagram
    records (series ``dpm_thesis``)."""
    out = []
    for ref, rec in study:
        out.append({"series": "dpm_thesis", "inclination_deg": ref["inclination_deg"],
                    "fall_height_m": ref["fall_height_m"], "regime": rec["regime"],
                    "metrics": rec["metrics"], "case_id": ref["name"],
                    "particle_diameter_m": ref["particle_diameter_m"]})
    return out


def _cell(rec, key, scale, fmt):
    """(text, {"mean", "half_width"} or None) of one model's value."""
    if rec is None:
        return "-", None
    m = rec.get("metrics", {})
    v = m.get(key)
    if v is None:
        v = rec.get(key, (rec.get("extra") or {}).get(key))
    if v is None:
        return "-", None
    err = ((rec.get("errors") or {}).get(key) or {}).get("half_width")
    txt = fmt.format(v * scale) + (f" &plusmn; {fmt.format(err * scale)}" if err is not None
                                   else " (no error bar)")
    return txt, {"mean": v, "half_width": err}


def table(dpm_rec, swe_rec) -> str:
    """The headline table (HTML)."""
    from compare.metrics import significant

    head = ("quantity", "DPM, reference/thesis-steady", "shallow flow, matched inputs",
            "thesis (Fransen 2012)", "DPM vs shallow flow")
    rows = []
    for key, label, scale, fmt in ROWS:
        dt, dv = _cell(dpm_rec, key, scale, fmt)
        st, sv = _cell(swe_rec, key, scale, fmt)
        th = THESIS.get(key)
        sig = significant(dv, sv)
        verdict = {True: "<b>significant</b>", False: "within the error bars",
                   None: "n/a (a value or error bar missing)"}[sig]
        rows.append([html.escape(label), dt, st,
                     "-" if th is None else fmt.format(th * scale), verdict])
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    b = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{b}</table>"


def section(recs, reference_dir=REFERENCE_DIR, study=None) -> str:
    """The report's first section (HTML). ``study``: :func:`load_study` of the thesis-scale
    folders beside ``reference_dir`` (loaded here when not given)."""
    if study is None:
        study = load_study(thesis_references(Path(reference_dir).parent))
    ref = next((rec for r, rec in study if Path(r["dir"]) == Path(reference_dir)), None)
    if ref is None:
        ref = load_reference(reference_dir)
    swe = matched_swe(recs, reference_dir)
    notes = []
    if ref is None:
        notes.append(f"The thesis-scale DPM reference <code>{html.escape(str(reference_dir))}"
                     "</code> does not exist yet: the DPM column is empty until it is produced "
                     "(fields.nc and metrics.json; docs/studies.md).")
    elif ref["run"].get("complete") is False:
        span = ref["extra"].get("averaged_s") or [float("nan")] * 2
        notes.append(f"Interim DPM reference: the run had reached t = "
                     f"{ref['run'].get('simulated_s', float('nan')):.2f} s of its 3 s when it was "
                     f"reduced (averaged over t = {span[0]:.2f}-{span[1]:.2f} s); the flow on the "
                     "plate had not reached the thesis's steady state, so the DPM column is not "
                     "yet the steady case.")
    if swe is None:
        notes.append("No matched shallow-flow case (<code>swe_thesis</code>) in these results: "
                     "it is added to the default sweep once the reference exists and "
                     "<code>swe.jet.from_dpm</code> is available.")
    err_note = ("Uncertainties: DPM, 95 % t-interval over independent time windows; shallow "
                "flow, |m(dx) - m(2 dx)| (grid convergence). A difference is significant only "
                "beyond both. The jump strength max |dh/dy| scales with the number of cells "
                "across the shock and is shown only beside the thesis's 200 mm/m.")
    out = ("<h2>Headline: the thesis's steady case (zeta = 26.7 deg, H_f = 50 mm, "
           "D = 15 mm)</h2>" + "".join(f"<p><b>{n}</b></p>" for n in notes)
           + table(ref, swe) + f"<p class=note>{err_note}</p>")
    if study:
        out += ("<h3>The thesis's parameter study at the thesis's scale (d = 0.6 mm)</h3>"
                + study_table(recs, study)
                + "<p class=note>Each committed <code>reference/thesis-*</code> DPM run, measured "
                "with compare.metrics, beside the shallow flow matched to its own jet "
                "(<code>swe_thesis</code>) and the thesis's numbers (Fransen 2012, §5.7-5.9). "
                "DPM: mean (95 % interval over independent windows). *: the two models differ "
                "beyond both uncertainties. The DPM cases of the sweep itself run at the "
                "<code>quick</code> scale (d doubled), a different scale.</p>")
    return out
