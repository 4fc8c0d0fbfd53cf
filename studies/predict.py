"""Does the shallow flow predict the particles? Each DPM case beside its matched shallow flow,
for each model variant, scored against fixed criteria.

    granjet predict DPM [DPM ...] --out DIR [--variants NAME ...] [--rerun]
    python -m studies.predict DPM [DPM ...] --out DIR            (the same command)

DPM: a ``granjet compare`` output folder (``dpm_fields.nc``, ``metrics.json`` with the
windows' spread; its ``source_run`` holds the run's inputs) or a reference folder
(``fields.nc``, ``metrics.json``, ``inputs.json``). For each, each variant's matched shallow
flow (``swe.from_dpm``: the run's flux, impact point, impact speed, jet radius, phi, plate) is
run on the DPM Fields' grid to steady state, seen through the particles' coarse-graining
kernel (its h, hu, hv convolved with the kernel the DPM Fields were made with,
compare.coarse_grain.through_kernel: a 2.5 mm Gaussian smooths a jump over ~6 mm, wider than
the shallow flow's), measured with the same compare.metrics functions (the same stagnation
rule: the foot of the neutral streamline; the lowest point and the least depth searched
outside the jet's footprint, where the particles hold a heap and the shallow flow its supply
annulus) and scored:

* region length (stagnation to the lowest point), maximum width, minimum depth, x of the lowest
  point, the steady-box depth: within 15 % of the particles' value or within twice its error
  bar (95 % half-width over time windows), whichever is wider;
* the same regime (none / blunted / teardrop);
* the centreline depth profile within 20 % (L1 over the wet centreline, outside the jet's
  footprint).

Variants (:data:`VARIANTS`): ``jg-illustrative`` (Johnson & Gray's inviscid impact, the
hand-picked friction), ``jg-calibrated`` (inviscid impact, the friction law calibrated on our
DPM chute flows), ``dissipative`` (the impact with Coulomb friction on the jet's normal
momentum flux, swe.jet's ``impact="dissipative"``, with the calibrated law),
``dissipative-illustrative`` (the same impact with the hand-picked friction),
``dissipative-thin`` (the same impact with the law refitted to a jet's thin sheet,
``granjet thin-friction``), ``dissipative-thin-landing`` (``dissipative-thin`` with the sheet
supplied where the particles' falling column joins the layer: the centroid and disc-equivalent
radius of the column's force on it, compare.budget.landing_footprint, instead of the jet axis's
foot on the plate and the column's radius above the heap). The calibrated laws are laws of
h / d: each case gets the law made of its own particles (``swe.jet.calibrated_friction`` at
the run's diameter).
Writes ``DIR/predictions.json`` and ``DIR/<case>_centreline.png``, the shallow-flow Fields to
``CACHE/<case>_<variant>.nc`` (default ``DIR/swe``; reused unless --rerun or the DPM folder's
inputs.json, config.toml, diagnostics.csv or metrics.json changed since); prints one table
row per case and variant. --keep keeps what DIR/predictions.json already holds for the cases
and variants not run this time, while their DPM folder is unchanged (the centreline figure then
draws the cached ones).

example:
  granjet predict runs/quick_cmp reference/thesis-steady --out results/predict
  granjet predict reference/thesis-steady reference/quick-26.7deg --cell-size-per-d 1.667 \
      --out reference/prediction --cache results/predict-swe
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from granjet.errors import ConfigError, GranjetError

SCORED = ("length_m", "max_width_m", "h_min_m", "lowest_x_m", "h_mean_box_m")
"""The metrics the prediction is scored on (compare.metrics.ShockMetrics names)."""
REL_TOL = 0.15
"""Relative tolerance of a scored metric [1]."""
ERR_FACTOR = 2.0
"""... or this many of the particles' 95 % half-widths, whichever is wider."""
PROFILE_TOL = 0.20
"""L1 tolerance of the centreline depth profile outside the jet's footprint [1]."""
JUMP_FRACTION = 0.5
"""Besides the scored maximum width, predictions.json records both models' widest section
among those whose depth jump is at least this fraction of the region's mean jump height
(compare.metrics.shock_metrics' ``min_jump_fraction``; unscored): at the thesis's scale the
particles' widest section is otherwise a 0.1-0.3 d bump in the region's closing tail."""


def _variants():
    import importlib
    J = importlib.import_module("swe.jet")
    # a name of swe.jet.CALIBRATED: swe.from_dpm makes the law of the run's own particles
    v = {"jg-illustrative": dict(friction=J.ILLUSTRATIVE_FRICTION, impact="inviscid"),
         "jg-calibrated": dict(friction="closure", impact="inviscid"),
         "dissipative": dict(friction="closure", impact="dissipative"),
         "dissipative-illustrative": dict(friction=J.ILLUSTRATIVE_FRICTION,
                                          impact="dissipative"),
         "dissipative-thin": dict(friction="thin", impact="dissipative"),
         # the impact supplied where the particles' column joins the layer (run_variant)
         "dissipative-thin-landing": dict(friction="thin", impact="dissipative",
                                          footprint="landing")}
    return v


VARIANT_NAMES = ("jg-illustrative", "jg-calibrated", "dissipative", "dissipative-illustrative",
                 "dissipative-thin", "dissipative-thin-landing")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granjet predict", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dpm", nargs="+", metavar="DPM",
                    help="granjet compare output folder or reference folder")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--variants", nargs="+", choices=VARIANT_NAMES, default=list(VARIANT_NAMES),
                    help=f"model variants (default: all: {' '.join(VARIANT_NAMES)})")
    ap.add_argument("--t-end", type=float, default=4.0,
                    help="longest simulated time of a shallow-flow run [s] (it stops when "
                         "steady; default 4.0)")
    ap.add_argument("--cell-size-per-d", type=float,
                    help="shallow-flow cell size in particle diameters of each case (default: "
                         "the DPM Fields' grid spacing); the metrics do not depend on the grid")
    ap.add_argument("--cache", help="folder of the shallow-flow Fields (default: DIR/swe)")
    ap.add_argument("--rerun", action="store_true",
                    help="run the shallow flows again even where DIR holds their Fields")
    ap.add_argument("--keep", action="store_true",
                    help="keep DIR/predictions.json's other cases and variants (default: the "
                         "file holds this run's only)")
    return ap


# ----------------------------------------------------------------------------- one case
def load_dpm(path: Path) -> dict:
    """Fields, metrics with error bars and the inputs folder of one DPM case."""
    from studies.budget import read_reduction

    path = Path(path)
    red = read_reduction(path)
    if red is None:
        raise ConfigError(f"DPM = {str(path)!r} holds neither fields.nc (a reference folder) "
                          "nor dpm_fields.nc (a granjet compare folder)")
    f, inputs, rec = red
    if not rec:
        raise ConfigError(f"DPM = {str(path)!r} has no metrics.json (the error bars come from "
                          "its windows' spread)")
    if inputs is None or not (inputs / "inputs.json").is_file():
        raise ConfigError(f"DPM = {str(path)!r}: its run folder {str(inputs)!r} has no "
                          "inputs.json (the matched shallow flow needs the run's inputs)")
    if "time" in f["h"].dims:
        f = f.isel(time=-1)
    # a reference folder's metrics.json names the windows' spread "spread", compare's
    # "dpm_spread"
    spread = rec.get("spread") or rec.get("dpm_spread") or {}
    return {"fields": f, "spread": spread, "inputs": inputs, "name": path.name}


def run_variant(case: dict, kw: dict, t_end: float, cell_size_per_d: float | None = None):
    """The matched shallow flow of ``case`` with the variant's keywords, on its grid (or with
    cells of ``cell_size_per_d`` particle diameters)."""
    import swe

    f = case["fields"]
    dx = (float(f["x"].values[1] - f["x"].values[0]) if cell_size_per_d is None
          else cell_size_per_d * float(f.attrs["particle_diameter_m"]))
    kw = dict(kw)
    if kw.pop("footprint", "column") == "landing":
        from compare.budget import landing_footprint
        xc, yc, r = landing_footprint(f)
        kw.update(impact_x=xc, impact_y=yc, impact_radius=r)
    sc = swe.from_dpm(case["inputs"], phi=float(f.attrs["phi"]), cell_size_m=dx, **kw)
    t0 = time.perf_counter()
    sol = sc.solve(t_end, n_out=1, steady_tol=0.02, steady_interval=0.1, progress=False,
                   max_steps=int(25 * t_end / dx))
    out = sol.fields.isel(time=-1) if "time" in sol.fields.dims else sol.fields
    out.attrs.update(wall_s=time.perf_counter() - t0,
                     steady_time_s=(float(sol.steady_time) if sol.steady_time is not None
                                    else float("nan")))
    return out, sc


def centreline_l1(dpm, swe_f, y_c: float, x_from: float, h_wet: float) -> float:
    """``sum |h_swe - h_dpm| / sum h_dpm`` on the centreline row nearest ``y_c`` [m], over the
    cells down-slope of ``x_from`` [m] where the particles' flow is wet (h > h_wet [m])."""
    x = dpm["x"].values
    hd = dpm["h"].sel(y=y_c, method="nearest").values
    # the shallow flow's centreline on the particles' cells (its grid may differ)
    hs = swe_f["h"].sel(y=y_c, method="nearest").fillna(0.0).interp(x=x).values
    sel = (x > x_from) & np.isfinite(hd) & (hd > h_wet)
    if not sel.any():
        return float("nan")
    return float(np.sum(np.abs(np.nan_to_num(hs[sel]) - hd[sel])) / np.sum(hd[sel]))


def score(m_dpm: dict, spread: dict, m_swe: dict, reg_dpm: str, reg_swe: str,
          l1: float) -> dict:
    """Per scored metric: both values, the tolerance (max of REL_TOL |dpm| and ERR_FACTOR
    half-widths) and pass (None where neither model has the enclosed region: not a miss); the
    regimes; the profile's L1; ``all`` passes."""
    rows = {}
    for k in SCORED:
        a, b = m_dpm.get(k), m_swe.get(k)
        hw = (spread.get(k) or {}).get("half_width")
        tol = None if a is None else max(REL_TOL * abs(a), ERR_FACTOR * (hw or 0.0))
        # neither model has the region (both regimes 'none'): nothing to compare, no miss
        ok = (None if a is None and b is None else
              bool(a is not None and b is not None and abs(b - a) <= tol))
        rows[k] = {"dpm": a, "dpm_half_width": hw, "swe": b, "tolerance": tol,
                   "rel_diff": (None if a in (None, 0) or b is None else (b - a) / abs(a)),
                   "pass": ok}
    rows["regime"] = {"dpm": reg_dpm, "swe": reg_swe, "pass": reg_dpm == reg_swe}
    rows["centreline_l1"] = {"value": l1, "tolerance": PROFILE_TOL,
                             "pass": bool(np.isfinite(l1) and l1 <= PROFILE_TOL)}
    rows["all"] = all(r["pass"] is not False for r in rows.values())
    return rows


def _regime(fields, m) -> str:
    from compare.metrics import regime
    return str(regime(fields, m)["regime"])


def _fig(case, runs, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from compare.plots import save_png

    f = case["fields"]
    yc = float(case["metrics"]["stagnation_y_m"] or f["y"].values.mean())
    fig, ax = plt.subplots(1, 2, figsize=(13, 4), constrained_layout=True)
    ax[0].plot(f["x"].values, f["h"].sel(y=yc, method="nearest").values * 1e3, "k-", lw=2,
               label="DPM")
    xm = float(case["metrics"].get("max_width_x_m") or f["x"].values.mean())
    ax[1].plot(f["y"].values, f["h"].sel(x=xm, method="nearest").values * 1e3, "k-", lw=2,
               label="DPM")
    for name, (sf, _) in runs.items():
        ax[0].plot(sf["x"].values, sf["h"].sel(y=yc, method="nearest").values * 1e3, "--",
                   label=name)
        ax[1].plot(sf["y"].values, sf["h"].sel(x=xm, method="nearest").values * 1e3, "--",
                   label=name)
    ax[0].set_xlabel("x [m], centreline")
    ax[1].set_xlabel(f"y [m] at x = {xm * 1e3:.0f} mm (the particles' widest section)")
    for a in ax:
        a.set_ylabel("h [mm]")
    ax[0].legend()
    fig.suptitle(case["name"])
    return save_png(fig, path, palette=True)


def _width_jumps(m) -> dict:
    """The widest section among real jumps (:data:`JUMP_FRACTION`): width and x [m]."""
    return ({"fraction": JUMP_FRACTION, "max_width_m": m.max_width_m,
             "max_width_x_m": m.max_width_x_m} if m.found else None)


def _cached(nc: Path, fingerprint: str):
    """A cached shallow-flow Fields, its steady, last state if it has a time; None when it was
    matched to another version of the DPM folder (``studies.store.source_fingerprint``)."""
    from granjet.fields import read_fields
    sf = read_fields(nc)
    if sf.attrs.get("matched_fingerprint") != fingerprint:
        return None
    return sf.isel(time=-1) if "time" in sf["h"].dims else sf


def predict(paths, out: Path, variants, t_end: float, rerun: bool = False,
            cache: Path | None = None, cell_size_per_d: float | None = None,
            keep: bool = False) -> dict:
    from compare.budget import impact_zone
    from compare.metrics import shock_metrics, wet_depth
    from granjet.fields import write_netcdf

    table = _variants()
    unknown = [v for v in variants if v not in table]
    if unknown:
        raise ConfigError(f"variants {unknown} are not available in this installation's swe "
                          f"(have {sorted(table)})")
    cases = [load_dpm(p) for p in paths]     # all inputs checked before any run
    from compare.coarse_grain import kernel_params, through_kernel
    for case in cases:
        case["kernel"] = kernel_params(case["fields"])
    if any(table[v].get("footprint") == "landing" for v in variants):
        from compare.budget import landing_footprint
        for case in cases:
            try:
                landing_footprint(case["fields"])
            except ConfigError as e:
                raise ConfigError(f"DPM = {case['name']!r}: the landing variant needs its "
                                  f"column's footprint: {e}") from None
    out.mkdir(parents=True, exist_ok=True)
    cache = out / "swe" if cache is None else Path(cache)
    cache.mkdir(parents=True, exist_ok=True)
    res = {"criteria": {"scored": list(SCORED), "rel_tol": REL_TOL, "err_factor": ERR_FACTOR,
                        "profile_l1_tol": PROFILE_TOL,
                        "shallow_flow_seen": "through each case's coarse-graining kernel"},
           "cases": {}}
    old = {}
    if keep and (out / "predictions.json").is_file():
        prev = json.loads((out / "predictions.json").read_text())
        if prev.get("criteria") != res["criteria"]:
            raise ConfigError(f"--keep: {out / 'predictions.json'} was scored on other "
                              "criteria; rerun every case without --keep")
        old = prev["cases"]
        res["cases"].update(old)
    from studies.store import source_fingerprint
    for case in cases:
        f = case["fields"]
        # what the shallow flow is matched to: a cached run or a kept record of another
        # version of the folder (a regenerated reference) is not reused
        fp = source_fingerprint(case["inputs"])
        inp = json.loads((case["inputs"] / "inputs.json").read_text())
        imp = (inp["impact_x_m"], inp["impact_y_m"])
        foot = impact_zone(f, imp, 0.5 * inp["nozzle_diameter_m"])
        m_dpm = shock_metrics(f, footprint=foot)[0]
        case["metrics"] = m_dpm.to_dict()
        wj = shock_metrics(f, footprint=foot, min_jump_fraction=JUMP_FRACTION)[0]
        x_from = float(np.max(np.where(foot.any(axis=0), f["x"].values, -np.inf)))
        reg_dpm = _regime(f, m_dpm)
        runs, crec = {}, {"dpm": case["metrics"], "dpm_regime": reg_dpm,
                          "dpm_spread": case["spread"], "inputs": str(case["inputs"]),
                          "fingerprint": fp, "variants": {},
                          "dpm_max_width_jumps": _width_jumps(wj)}
        for name in variants:
            nc = cache / f"{case['name']}_{name}.nc"
            sf = _cached(nc, fp) if nc.is_file() and not rerun else None
            if sf is None:
                sf, _ = run_variant(case, table[name], t_end, cell_size_per_d)
                sf.attrs["matched_fingerprint"] = fp
                write_netcdf(sf, nc)
            raw = sf
            # measured as the particles are: through the kernel their fields were made with
            sf = through_kernel(raw, case["kernel"])
            runs[name] = (sf, None)
            foot_s = impact_zone(sf, imp, 0.5 * inp["nozzle_diameter_m"])
            m_swe = shock_metrics(sf, footprint=foot_s)[0]
            wj_s = shock_metrics(sf, footprint=foot_s, min_jump_fraction=JUMP_FRACTION)[0]
            m_raw = shock_metrics(raw, footprint=foot_s)[0]
            l1 = centreline_l1(f, sf, float(imp[1]), x_from, wet_depth(f))
            reg_swe = _regime(sf, m_swe)
            crec["variants"][name] = {
                "metrics": m_swe.to_dict(), "regime": reg_swe,
                "metrics_unsmoothed": m_raw.to_dict(), "regime_unsmoothed": _regime(raw, m_raw),
                "max_width_jumps": _width_jumps(wj_s),
                "wall_s": sf.attrs.get("wall_s"), "steady_time_s": sf.attrs.get("steady_time_s"),
                "score": score(case["metrics"], case["spread"], m_swe.to_dict(), reg_dpm,
                               reg_swe, l1)}
        if case["name"] in old and old[case["name"]].get("fingerprint") == fp:
            crec["variants"] = {**old[case["name"]]["variants"], **crec["variants"]}
            for name in crec["variants"]:
                nc = cache / f"{case['name']}_{name}.nc"
                sf = _cached(nc, fp) if name not in runs and nc.is_file() else None
                if sf is not None:
                    runs[name] = (through_kernel(sf, case["kernel"]), None)
        elif case["name"] in old:
            print(f"--keep: {case['name']}'s kept variants were matched to another version of "
                  f"{case['inputs']}: dropped")
        _fig(case, runs, out / f"{case['name']}_centreline.png")
        res["cases"][case["name"]] = crec
    from granjet.atomic import atomic_open
    with atomic_open(out / "predictions.json") as fh:
        json.dump(res, fh, indent=1, default=float)
    return res


def print_table(res) -> None:
    def mm(v):
        return "-" if v is None else f"{v * 1e3:.1f}"

    print(f"{'case':18s} {'variant':16s} {'regime':>18s} " + " ".join(
        f"{k[:-2]:>16s}" for k in SCORED) + f" {'L1':>5s} pass")
    for cname, c in res["cases"].items():
        for vname, v in c["variants"].items():
            s = v["score"]
            cells = [f"{mm(s[k]['swe'])}/{mm(s[k]['dpm'])}"
                     f"{'*' if s[k]['pass'] else ' ' if s[k]['pass'] is False else 'n'}"
                     for k in SCORED]
            print(f"{cname:18s} {vname:16s} {v['regime'] + '/' + c['dpm_regime']:>18s} "
                  + " ".join(f"{x:>16s}" for x in cells)
                  + f" {s['centreline_l1']['value']:5.2f} {'yes' if s['all'] else 'no'}")
    print("cells: shallow flow / particles [mm], * within the tolerance, n neither model has "
          "the region")


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if not (args.t_end > 0):
        ap.error(f"--t-end {args.t_end} must be > 0 s")
    if args.cell_size_per_d is not None and not (args.cell_size_per_d > 0):
        ap.error(f"--cell-size-per-d {args.cell_size_per_d} must be > 0")
    try:
        res = predict([Path(p) for p in args.dpm], Path(args.out), args.variants, args.t_end,
                      args.rerun, Path(args.cache) if args.cache else None,
                      args.cell_size_per_d, keep=args.keep)
    except (ValueError, GranjetError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print_table(res)
    print(f"wrote {args.out}/predictions.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
