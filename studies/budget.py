"""The particles' depth-integrated momentum budget beside the shallow-flow model's terms.

    granjet budget RUN_OR_REFERENCE [--out DIR] [--swe FIELDS.nc] [--friction NAME]
    python -m studies.budget RUN_OR_REFERENCE [--out DIR]          (the same command)

RUN_OR_REFERENCE is a DPM run directory (``snapshots/``; reduced first with
``granjet compare``'s defaults into ``DIR/cg/``), a ``granjet compare`` output folder
(``dpm_fields.nc``) or a reference folder (``fields.nc``, ``inputs.json``). Every term of the
depth-averaged momentum equations is evaluated on the particles' own coarse-grained fields
(compare.budget), beside the shallow-flow model's version of the three it assumes (shape factor
1, hydrostatic pressure with K = 1, the friction law at the particles' h and Fr), and the
matched shallow-flow jet (``swe.from_dpm``: the run's flux, impact point, impact speed, jet
radius and phi) is run on the same grid for the profiles; its fields are seen through the
particles' coarse-graining kernel (compare.coarse_grain.through_kernel, as granjet predict) and
both models' metrics leave the jet's footprint out of the lowest point and the least depth.
Writes to DIR (default
``RUN_OR_REFERENCE/budget``), each file atomically:

  budget.json       per region (impact footprint, the sheet inside the enclosed region, the
                    jump band, outside) the mean of every term and each diagnostic as the ratio
                    of the region's sums; both models' metrics; per region the model's friction
                    and pressure over the particles'; both models' sheet on rings around the
                    impact (volume flux, down-slope speed, depth and share of the flux)
  profiles.png      h, u, Fr of both models on the centreline and three cross-sections
  terms.png         maps of each term (x component over the local weight rho_a g)
  diagnostics.png   maps of shape factor, earth-pressure ratio, mu_eff against the law's mu,
                    hydrostatic ratio
  swe_fields.nc     the matched shallow-flow Fields (reused by a rerun unless --rerun-swe)

example:
  granjet budget runs/quick --out runs/quick_budget
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from granjet.errors import ConfigError, GranjetError

BAND_PER_D = 5.0
"""Width of the jump band outside the enclosed region, in particle diameters."""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granjet budget", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("source", metavar="RUN_OR_REFERENCE",
                    help="DPM run directory, granjet compare output folder or reference folder")
    ap.add_argument("--out", help="output folder (default: RUN_OR_REFERENCE/budget)")
    ap.add_argument("--swe", help="matched shallow-flow Fields NetCDF to use instead of running "
                                  "swe.from_dpm")
    ap.add_argument("--friction", default="default",
                    help="friction law of the model terms and the matched run: 'default' (the "
                         "calibrated law), or a name of swe.jet.FRICTION_LAWS (default: default)")
    ap.add_argument("--swe-t-end", type=float, default=4.0,
                    help="longest simulated time of the matched shallow-flow run [s] "
                         "(it stops earlier when steady; default 4.0)")
    ap.add_argument("--rerun-swe", action="store_true",
                    help="run the matched shallow flow again even if DIR/swe_fields.nc exists")
    ap.add_argument("--no-swe", action="store_true",
                    help="no matched shallow-flow run: the budget and the model terms only")
    return ap


# ----------------------------------------------------------------------------- inputs
def _read(path: Path):
    from granjet.fields import read_fields
    return read_fields(path)


def read_reduction(src: Path):
    """A reduced DPM run: (Fields, the run folder with inputs.json/diagnostics.csv for
    swe.from_dpm or None, its metrics.json dict or {}) of a reference folder (fields.nc) or a
    granjet compare folder (dpm_fields.nc, whose ``source_run`` attr names the run); None
    for a folder that is neither."""
    src = Path(src)
    mj = src / "metrics.json"
    rec = json.loads(mj.read_text()) if mj.is_file() else {}
    if (src / "fields.nc").is_file():                       # a reference folder
        return _read(src / "fields.nc"), src, rec
    if (src / "dpm_fields.nc").is_file():                   # a granjet compare folder
        f = _read(src / "dpm_fields.nc")
        run = Path(str(f.attrs.get("source_run", "")))
        return f, (run if (run / "inputs.json").is_file() else None), rec
    return None


def dpm_fields(src: Path, out: Path):
    """(Fields, folder with inputs.json/diagnostics.csv for swe.from_dpm, metrics.json dict)
    of a reduced run (:func:`read_reduction`), or of a run directory reduced first into
    ``out/cg`` with granjet compare's defaults."""
    red = read_reduction(src)
    if red is not None:
        return red
    if (src / "snapshots").is_dir():                         # a run directory
        from compare.cli import main as compare_main
        cg = out / "cg"
        rc = compare_main([str(src), "--out", str(cg)])
        if rc != 0:
            raise ConfigError(f"granjet compare {src} failed (exit {rc}); see its message above")
        return _read(cg / "dpm_fields.nc"), src, json.loads((cg / "metrics.json").read_text())
    raise ConfigError(f"RUN_OR_REFERENCE = {str(src)!r} holds neither fields.nc (a reference "
                      "folder), dpm_fields.nc (a granjet compare folder) nor snapshots/ (a run)")


def friction(name: str, particle_diameter_m: float | None = None):
    """The law ``name``; 'default' and the laws calibrated on our particles are made for
    particles of ``particle_diameter_m`` (swe.jet.calibrated_friction)."""
    import importlib
    J = importlib.import_module("swe.jet")   # the module, not the function swe.jet
    if name == "default":
        name = "closure"
    if name in J.CALIBRATED:
        return J.calibrated_friction(name, particle_diameter_m)
    if name not in J.FRICTION_LAWS:
        raise ConfigError(f"friction = {name!r} is not allowed: must be 'default' or one of "
                          f"{sorted(J.FRICTION_LAWS)}")
    return J.FRICTION_LAWS[name]


def matched_swe(inputs_dir: Path, fields, law, t_end: float):
    """The matched shallow-flow jet on the DPM Fields' grid, run to steady (last snapshot)."""
    import swe

    dx = float(fields["x"].values[1] - fields["x"].values[0])
    sc = swe.from_dpm(inputs_dir, phi=float(fields.attrs["phi"]), cell_size_m=dx, friction=law)
    t0 = time.perf_counter()
    sol = sc.solve(t_end, n_out=1, steady_tol=0.02, steady_interval=0.1, progress=False,
                   max_steps=int(25 * t_end / dx))
    f = sol.fields.isel(time=-1) if "time" in sol.fields.dims else sol.fields
    f.attrs["wall_s"] = time.perf_counter() - t0
    f.attrs["steady_time_s"] = (float(sol.steady_time) if sol.steady_time is not None
                                else float("nan"))
    return f, sc


# ----------------------------------------------------------------------------- the budget
def evaluate(fields, law, *, impact_xy, jet_radius, band_m):
    """Budget Dataset, region masks and region means of the DPM Fields (compare.budget), with
    the model terms of friction law ``law`` at the particles' h and Fr."""
    from compare.budget import impact_zone, momentum_budget, region_means, regions
    from compare.metrics import enclosed_region

    h = np.asarray(fields["h"].values, float)
    fr = np.asarray(fields["Fr"].values, float)
    ok = np.isfinite(h) & np.isfinite(fr) & (h > 0)
    mu = np.full(h.shape, np.nan)
    mu[ok] = np.asarray(law.mu(h[ok], fr[ok]), float)
    b = momentum_budget(fields, mu=mu, K=1.0)
    region, _, _ = enclosed_region(fields)
    masks = regions(fields, region, impact_zone(fields, impact_xy, jet_radius), band_m)
    return b, masks, region_means(b, masks)


def assumptions(means: dict) -> dict:
    """Per region, how far each of the model's assumptions is from the particles: the model's
    friction and pressure terms over the particles' (along the flow), the shape factor, the
    earth-pressure ratio, mu_eff against the law's mu, and the residuals over the weight."""
    out = {}
    for name, r in means.items():
        if not r.get("cells"):
            continue

        def ratio(a, b, r=r):
            va, vb = r.get(a), r.get(b)
            return va / vb if va is not None and vb not in (None, 0.0) else None

        out[name] = {"friction_model_over_particles": ratio("base_model_s", "base_s"),
                     "pressure_model_over_particles": ratio("stress_model_s", "stress_s"),
                     "shape_factor_chi": r.get("chi"), "earth_pressure_K": r.get("K_ss"),
                     "mu_eff": r.get("mu_eff"), "mu_law": r.get("mu_model"),
                     "hydrostatic_ratio": r.get("hydrostatic"),
                     "residual_per_weight": r.get("residual_s_per_weight"),
                     "model_residual_per_weight": r.get("residual_model_s_per_weight"),
                     "cells": r["cells"]}
    return out


# ----------------------------------------------------------------------------- figures
def _fig_profiles(dpm, swe_f, m_dpm, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from compare.plots import save_png

    yc = m_dpm.stagnation_y_m if math.isfinite(m_dpm.stagnation_y_m) else \
        float(dpm.attrs.get("impingement_y_m", dpm["y"].values.mean()))
    x = dpm["x"].values
    xs = [m_dpm.stagnation_x_m + f * (m_dpm.x_end_m - m_dpm.stagnation_x_m)
          for f in (0.25, 0.5, 0.9)] if m_dpm.found else list(np.quantile(x, [0.3, 0.5, 0.7]))
    rows = (("h", 1e3, "h [mm]"), ("u", 1.0, "u [m/s]"), ("Fr", 1.0, "Fr"))
    fig, ax = plt.subplots(3, 4, figsize=(15, 8.5), constrained_layout=True, squeeze=False)
    for r, (var, sc, lab) in enumerate(rows):
        for f, style, name in ((dpm, "-", "DPM"), (swe_f, "--", "shallow flow")):
            if f is None:
                continue
            ax[r, 0].plot(f["x"].values, f[var].sel(y=yc, method="nearest").values * sc,
                          style, label=name)
            for c, x0 in enumerate(xs, start=1):
                ax[r, c].plot(f["y"].values, f[var].sel(x=x0, method="nearest").values * sc,
                              style, label=name)
        ax[r, 0].set_xlabel("x [m] (centreline)")
        ax[r, 0].set_ylabel(lab)
        for c, x0 in enumerate(xs, start=1):
            ax[r, c].set_xlabel(f"y [m] at x = {x0 * 1e3:.0f} mm")
        if var == "Fr":
            for a in ax[r]:
                a.axhline(1.0, color="0.6", lw=0.8)
    ax[0, 0].legend()
    return save_png(fig, path, palette=True)


def _fig_maps(b, fields, names, path, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from compare.plots import save_png

    n = len(names)
    cols = 3
    rows = (n + cols - 1) // cols
    x, y = fields["x"].values, fields["y"].values
    fig, axes = plt.subplots(rows, cols, figsize=(15, 2.9 * rows + 0.5), squeeze=False,
                             constrained_layout=True)
    fr = np.ma.masked_invalid(np.asarray(fields["Fr"].values, float))
    for k, (name, label, lim, cmap) in enumerate(names):
        a = axes[k // cols, k % cols]
        val = np.asarray(b[name].values, float)
        if name.endswith(("_x", "_s")):
            val = val / np.asarray(b["rho_g"].values, float)
        im = a.pcolormesh(x, y, np.ma.masked_invalid(val), vmin=lim[0], vmax=lim[1], cmap=cmap,
                          shading="nearest")
        if np.nanmax(fr) > 1:
            a.contour(x, y, fr, levels=[1.0], colors="k", linewidths=0.8)
        a.set_aspect("equal")
        a.set_title(label, fontsize=9)
        fig.colorbar(im, ax=a, shrink=0.8)
    for k in range(n, rows * cols):
        axes[k // cols, k % cols].axis("off")
    fig.suptitle(title)
    return save_png(fig, path, palette=True)


TERM_MAPS = (("adv_x", "advection d(rho u u), over rho g", (-1, 1), "RdBu_r"),
             ("dev_x", "shape factor + fluctuations, over rho g", (-1, 1), "RdBu_r"),
             ("stress_x", "stress divergence dS (particles), over rho g", (-1, 1), "RdBu_r"),
             ("stress_model_x", "hydrostatic pressure, K = 1 (model), over rho g", (-1, 1),
              "RdBu_r"),
             ("base_x", "basal traction (particles), over rho g", (-1, 1), "RdBu_r"),
             ("base_model_x", "friction law at the particles' h, Fr, over rho g", (-1, 1),
              "RdBu_r"),
             ("column_x", "falling column's contacts, over rho g", (-1, 1), "RdBu_r"),
             ("grav_x", "gravity rho g sin(zeta), over rho g", (-1, 1), "RdBu_r"),
             ("residual_x", "residual (particles), over rho g", (-1, 1), "RdBu_r"))
DIAG_MAPS = (("chi", "shape factor chi", (0.8, 1.6), "viridis"),
             ("K_ss", "earth-pressure ratio K (along the flow)", (0.0, 2.0), "viridis"),
             ("hydrostatic", "S_zz / hydrostatic", (0.0, 2.0), "viridis"),
             ("mu_eff", "mu_eff (particles)", (0.0, 1.0), "viridis"),
             ("mu_model", "mu of the friction law", (0.0, 1.0), "viridis"))


SHEET_RINGS = (1.25, 1.5, 2.0, 3.0)
"""Radii of the sheet's rings, in the footprint's down-slope semi-axis R / cos(zeta)."""


def sheet(fields, impact_xy, radii) -> list:
    """The sheet leaving the impact on rings of ``radii`` [m] (compare.budget.sheet_profile,
    16 azimuth bins): per ring the volume flux [m^3/s], the flux-weighted radial speed over
    the ring and in the down-slope sector |theta| < 22.5 deg [m/s], that sector's mean depth
    [m] and its share of the flux (the sheet's angular distribution)."""
    from compare.budget import sheet_profile

    n = 16
    out = []
    for r in radii:
        p = sheet_profile(fields, impact_xy, r, n_theta=n)
        q = np.array(p["flux_per_rad"])[[0, -1]]
        u = np.array(p["radial_speed_m_s"])[[0, -1]]
        h = np.array(p["depth_m"])[[0, -1]]
        ok = np.isfinite(u) & (q > 0)
        out.append({"radius_m": r, "volume_flux_m3_s": p["volume_flux_m3_s"],
                    "mean_radial_speed_m_s": p["mean_radial_speed_m_s"],
                    "downslope_speed_m_s": float((q[ok] * u[ok]).sum() / q[ok].sum())
                    if ok.any() else None,
                    "downslope_depth_m": float(np.nanmean(h)) if np.isfinite(h).any() else None,
                    "downslope_flux_fraction": float(q.sum() * (2 * math.pi / n)
                                                     / p["volume_flux_m3_s"])
                    if p["volume_flux_m3_s"] > 0 else None})
    return out


# ----------------------------------------------------------------------------- command
def run(args) -> dict:
    from compare.metrics import shock_metrics
    from granjet.atomic import atomic_open
    from granjet.fields import write_netcdf

    src = Path(args.source)
    if not src.is_dir():
        raise ConfigError(f"RUN_OR_REFERENCE = {str(src)!r} is not a directory")
    out = Path(args.out) if args.out else src / "budget"
    law = friction(args.friction)          # fail before any work
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    fields, inputs_dir, mrec = dpm_fields(src, out)
    if "time" in fields["h"].dims:
        fields = fields.isel(time=-1)
    inp = json.loads((inputs_dir / "inputs.json").read_text()) if inputs_dir else {}
    d = float(fields.attrs.get("particle_diameter_m", 6e-4))
    law = friction(args.friction, d)       # the law of the run's own particles
    impact = (float(inp.get("impact_x_m", fields.attrs.get("impingement_x_m", np.nan))),
              float(inp.get("impact_y_m", fields.attrs.get("impingement_y_m", np.nan))))
    if not all(map(math.isfinite, impact)):
        raise ConfigError("the impact point is unknown: RUN_OR_REFERENCE needs inputs.json "
                          "(impact_x_m, impact_y_m) or Fields attrs impingement_x_m/_y_m")
    radius = 0.5 * float(inp.get("nozzle_diameter_m", fields.attrs["nozzle_diameter_m"]))
    swe_f = None
    if args.swe:
        swe_f = _read(Path(args.swe))
    elif not args.no_swe:
        cached = out / "swe_fields.nc"
        if cached.is_file() and not args.rerun_swe:
            swe_f = _read(cached)
        else:
            if inputs_dir is None:
                raise ConfigError("no run folder with inputs.json/diagnostics.csv for the "
                                  "matched shallow flow: pass --swe FIELDS.nc or --no-swe")
            swe_f, _ = matched_swe(inputs_dir, fields, law, args.swe_t_end)
            write_netcdf(swe_f, cached)
    if swe_f is not None and "time" in swe_f["h"].dims:
        swe_f = swe_f.isel(time=-1)
    if swe_f is not None:
        # seen as the particles are: through the kernel their fields were made with
        from compare.coarse_grain import kernel_params, through_kernel
        swe_f = through_kernel(swe_f, kernel_params(fields))
    b, masks, means = evaluate(fields, law, impact_xy=impact, jet_radius=radius,
                               band_m=BAND_PER_D * d)
    from compare.budget import impact_zone
    m_dpm, s_dpm = shock_metrics(fields, footprint=impact_zone(fields, impact, radius))
    res = {"source": str(src), "friction": repr(law), "impact_point_m": list(impact),
           "impact_footprint_radius_m": radius, "jump_band_m": BAND_PER_D * d,
           "regions": {"impact": "the jet's footprint: ellipse of semi-axes R / cos(zeta) "
                                 "down-slope and R across, R the nozzle radius",
                       "sheet": "the enclosed supercritical region outside the footprint",
                       "jump": f"cells within {BAND_PER_D:g} d outside the region",
                       "outside": "the rest of the flow"},
           "units": "N m^-2; *_per_weight: over the region's mean rho_a g",
           "means": means, "assumptions": assumptions(means),
           "dpm_metrics": m_dpm.to_dict(), "summary": {"dpm": s_dpm},
           "dpm_metrics_source": mrec.get("dpm", {}) if mrec else {}}
    a_fp = radius / math.cos(math.radians(float(fields.attrs["inclination_deg"])))
    radii = [k * a_fp for k in SHEET_RINGS]
    res["sheet"] = {"rings": "radii in the footprint's down-slope semi-axis R / cos(zeta): "
                             + ", ".join(f"{k:g}" for k in SHEET_RINGS),
                    "dpm": sheet(fields, impact, radii)}
    if swe_f is not None:
        m_swe, s_swe = shock_metrics(swe_f, footprint=impact_zone(swe_f, impact, radius))
        res["swe_metrics"] = m_swe.to_dict()
        res["summary"]["swe"] = s_swe
        res["sheet"]["swe"] = sheet(swe_f, impact, radii)
        res["swe_run"] = {"wall_s": swe_f.attrs.get("wall_s"),
                          "steady_time_s": swe_f.attrs.get("steady_time_s")}
    _fig_profiles(fields, swe_f, m_dpm, out / "profiles.png")
    _fig_maps(b, fields, TERM_MAPS, out / "terms.png",
              "momentum budget, x component over the local weight rho_a g (Fr = 1 in black)")
    _fig_maps(b, fields, DIAG_MAPS, out / "diagnostics.png",
              "the shallow-flow model's assumptions, measured on the particles")
    res["wall_s"] = time.perf_counter() - t0
    with atomic_open(out / "budget.json") as fh:
        json.dump(res, fh, indent=1, default=float)
    return res


def print_table(res) -> None:
    print(f"{'region':8s} {'cells':>6s} {'fric model/DPM':>15s} {'pres model/DPM':>15s} "
          f"{'chi':>6s} {'K':>6s} {'mu_eff':>7s} {'mu_law':>7s} {'resid/w':>8s} "
          f"{'model resid/w':>13s}")

    def f(v, fmt):
        return format(v, fmt) if v is not None else "-".rjust(len(format(0.0, fmt)))

    for name, a in res["assumptions"].items():
        print(f"{name:8s} {a['cells']:6d} {f(a['friction_model_over_particles'], '15.2f')} "
              f"{f(a['pressure_model_over_particles'], '15.2f')} "
              f"{f(a['shape_factor_chi'], '6.2f')} {f(a['earth_pressure_K'], '6.2f')} "
              f"{f(a['mu_eff'], '7.3f')} {f(a['mu_law'], '7.3f')} "
              f"{f(a['residual_per_weight'], '8.3f')} {f(a['model_residual_per_weight'], '13.3f')}")
    sh = res["sheet"]
    print(f"the sheet on rings around the impact ({sh['rings']}): "
          "radius, volume flux, down-slope speed, depth and share of the flux, particles" +
          (" / shallow flow" if "swe" in sh else ""))
    for i, d in enumerate(sh["dpm"]):
        rows = [d] + ([sh["swe"][i]] if "swe" in sh else [])
        print(f"  r = {d['radius_m'] * 1e3:5.1f} mm  Q " +
              " / ".join(f"{r['volume_flux_m3_s'] * 1e6:.1f}" for r in rows) + " cm^3/s  u " +
              " / ".join(f(r["downslope_speed_m_s"], ".3f") for r in rows) + " m/s  h " +
              " / ".join(f(r["downslope_depth_m"] and 1e3 * r["downslope_depth_m"], ".2f")
                         for r in rows) + " mm  down-slope share " +
              " / ".join(f(r["downslope_flux_fraction"], ".3f") for r in rows))
    for s in res["summary"].values():
        print(s)


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if not (args.swe_t_end > 0):
        ap.error(f"--swe-t-end {args.swe_t_end} must be > 0 s")
    try:
        res = run(args)
    except (ValueError, GranjetError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print_table(res)
    print(f"wrote {args.out or Path(args.source) / 'budget'}: budget.json, profiles.png, "
          f"terms.png, diagnostics.png in {res['wall_s']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
