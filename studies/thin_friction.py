"""The friction law extended to thin flows: the chute calibration refitted together with the
basal friction the particles show in a DPM jet's sheet.

    granjet thin-friction TRAIN [--held-out REF ...] [--out DIR]
    python -m studies.thin_friction TRAIN [--held-out REF ...] [--out DIR]   (the same)

The calibrated law (docs/closure.md) rests on steady chute flows of 5-31 particle diameters.
The jet's sheet is 1-5 d deep and not uniform; there the law extrapolates. The particles
measure their own friction there: the coarse-grained basal traction gives, cell by cell,
``mu_eff = -tau_b . s / tau_bz`` (compare.budget), a local constitutive reading at the
cell's h and Fr. This command

1. takes the sheet's cells of each reduced DPM case (a reference folder with the budget
   fields: ``fields.nc`` and ``inputs.json``): outside the jet's footprint (the ellipse of
   compare.budget.impact_zone), h >= 0.5 d, Fr >= 0.2, mu_eff finite; each cell weighted by
   its areal mass;
2. fits Weinhart et al.'s form mu = tan d1 + (tan d2 - tan d1) / (1 + beta h / (A d (Fr +
   gamma))) by least squares to the chute flows of the calibration (their mu = tan zeta at
   their h / d and Fr; the points the calibration fitted) and to TRAIN's sheet cells, the two
   sets weighted equally; A stays the calibration's (it comes from the arrested/flowing
   brackets, which the sheet does not see), so d1, d2, beta and gamma are fitted;
3. scores both laws on every case, TRAIN and the held-out ones alike: mass-weighted mu of the
   particles and of each law, overall and by depth (h < 3 d, 3-5 d, > 5 d), the RMS cell
   residual, the chute flows' mu residual (the calibration's own data) and the mean velocity
   of the calibration's held-out chute flows (closure.json ``validation``).

The laws are laws of h / d: a case's cells are compared with the law made of its own particles
(``swe.friction.from_closure(path, particle_diameter_m=d)``). Writes DIR (default
results/thin-friction), each file atomically:

  thin_friction.json          the fitted law in closure.json's form (``law``, ``params``,
                              ``species``), so ``swe.friction.from_closure`` reads it
  thin_friction_details.json  the fit (parameters, standard errors), every case's scores
  thin_friction.png           mu against h / d per case: particles, the calibrated law, the fit

example:
  granjet thin-friction reference/quick-26.7deg --held-out reference/quick-29deg \\
      reference/quick-23deg reference/quick-hf75 --out reference/thin-friction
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

H_MIN_PER_D = 0.5
"""Shallowest sheet cell the fit takes, in particle diameters."""
FR_MIN = 0.2
"""Slowest sheet cell the fit takes (Froude number)."""
DEPTH_BANDS = ((0.0, 3.0), (3.0, 5.0), (5.0, math.inf))
"""Depth bands of the scores, in particle diameters."""
BINS_PER_D = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 7.0, 10.0)
"""h / d bins of the figure."""


def _closure_path(arg) -> Path:
    if arg is not None:
        return Path(arg)
    from swe.jet import CLOSURE_PATH
    return Path(str(CLOSURE_PATH))


def chute_points(closure: dict) -> np.ndarray:
    """(n, 3) h / d, Fr and tan zeta of the calibration's fitted steady chute flows."""
    d = float(closure["params"]["d_m"])
    pts = [(p["h_m"] / d, p["Fr"], math.tan(math.radians(p["zeta_deg"])))
           for p in closure["points"] if p.get("in_fit")]
    if len(pts) < 4:
        raise ConfigError(f"the closure has {len(pts)} fitted chute points: at least 4 needed")
    return np.array(pts, float)


def sheet_cells(ref: Path) -> dict:
    """The sheet's cells of a reduced DPM case: h / d, Fr, mu_eff, areal mass, and d."""
    from compare.budget import has_budget_fields, impact_zone, momentum_budget
    from granjet.fields import open_fields

    fpath, ipath = ref / "fields.nc", ref / "inputs.json"
    for p in (fpath, ipath):
        if not p.is_file():
            raise ConfigError(f"case = {str(ref)!r} lacks {p.name}: pass a reference folder "
                              "(granjet thesis-reference --out)")
    f = open_fields(fpath)
    missing = has_budget_fields(f)
    if missing:
        raise ConfigError(f"case = {str(ref)!r} predates the budget fields (missing "
                          f"{', '.join(missing)}): reduce it again")
    inp = json.loads(ipath.read_text())
    d = float(f.attrs["particle_diameter_m"])
    foot = impact_zone(f, (inp["impact_x_m"], inp["impact_y_m"]), 0.5 * inp["nozzle_diameter_m"])
    mu_eff = momentum_budget(f, mu=None, K=1.0)["mu_eff"].values
    h, fr, w = (np.asarray(f[k].values, float) for k in ("h", "Fr", "mass_areal"))
    with np.errstate(invalid="ignore"):
        ok = (np.isfinite(h) & np.isfinite(fr) & np.isfinite(mu_eff) & np.isfinite(w) & ~foot
              & (h >= H_MIN_PER_D * d) & (fr >= FR_MIN) & (w > 0))
    if ok.sum() < 20:
        raise ConfigError(f"case = {str(ref)!r} has {int(ok.sum())} sheet cells (h >= "
                          f"{H_MIN_PER_D} d, Fr >= {FR_MIN}, outside the footprint): too few")
    return {"name": ref.name, "hd": h[ok] / d, "fr": fr[ok], "mu": mu_eff[ok], "w": w[ok],
            "d_m": d, "inclination_deg": float(f.attrs["inclination_deg"])}


def law_mu(theta, hd, fr):
    """Weinhart et al.'s law in h / d: theta = (tan d1, tan d2, beta / A, gamma)."""
    from swe.friction import pouliquen_mu
    t1, t2, b, g = theta
    return pouliquen_mu(t1, t2, b, 1.0, g, hd, fr)     # h and L = A d in units of d


def closure_theta(closure: dict) -> np.ndarray:
    q = closure["params"]
    return np.array([math.tan(math.radians(q["delta1_deg"])),
                     math.tan(math.radians(q["delta2_deg"])), q["beta"] / q["A"], q["gamma"]])


def fit(chute: np.ndarray, train: dict, theta0: np.ndarray):
    """Least squares of the law to the chute flows and the training cells, each set's weights
    summing to 1. Returns (theta, standard errors from the scaled covariance)."""
    from scipy.optimize import least_squares

    wc = np.full(len(chute), 1.0 / len(chute))
    wt = train["w"] / train["w"].sum()

    def residuals(theta):
        return np.r_[(law_mu(theta, chute[:, 0], chute[:, 1]) - chute[:, 2]) * np.sqrt(wc),
                     (law_mu(theta, train["hd"], train["fr"]) - train["mu"]) * np.sqrt(wt)]

    r = least_squares(residuals, theta0, bounds=([0.05, 0.1, 1e-4, -0.9], [1.5, 5.0, 50.0, 9.0]))
    if not r.success:
        raise ConfigError(f"the thin-flow fit did not converge: {r.message}")
    dof = max(len(r.fun) - len(r.x), 1)
    # the cells are spatially correlated (the kernel is ~2 cells wide): the errors below are
    # those of independent residuals, a lower bound
    cov = np.linalg.pinv(r.jac.T @ r.jac) * (2 * r.cost / dof) * (len(r.fun) / (len(chute) + 1))
    return r.x, np.sqrt(np.clip(np.diag(cov), 0.0, None))


def held_out_chute(closure: dict, theta) -> list:
    """The calibration's held-out steady chute flows (closure.json ``validation``) predicted by
    the law theta: its steady Froude number (swe.friction.Pouliquen.steady_froude, h in
    diameters), u = Fr sqrt(g cos(zeta) h)."""
    from swe.friction import Pouliquen

    d = float(closure["params"]["d_m"])
    t1, t2, b, g = theta
    law = Pouliquen(math.degrees(math.atan(t1)), math.degrees(math.atan(t2)), beta=b, L=1.0,
                    gamma=g)
    rows = []
    for v in closure.get("validation", []):
        try:
            fr = float(law.steady_froude(v["h_m"] / d, v["zeta_deg"]))
        except ValueError:              # no steady flow on that slope
            fr = float("nan")
        u = fr * math.sqrt(9.81 * math.cos(math.radians(v["zeta_deg"])) * v["h_m"])
        rows.append({"zeta_deg": v["zeta_deg"], "h_per_d": v["h_m"] / d,
                     "u_dpm_m_s": v["u_dpm_m_s"], "u_law_m_s": u,
                     "rel_error": u / v["u_dpm_m_s"] - 1.0})
    return rows


def _mean(v, w):
    return float(np.average(v, weights=w)) if len(v) else None


def score(cells: dict, laws: dict) -> dict:
    """Mass-weighted mu of the particles and of each law (theta), overall and by depth band,
    with each law's RMS cell residual."""
    hd, fr, mu, w = cells["hd"], cells["fr"], cells["mu"], cells["w"]
    out = {"cells": int(len(hd)), "d_m": cells["d_m"], "inclination_deg":
           cells["inclination_deg"], "bands": []}
    pred = {k: law_mu(t, hd, fr) for k, t in laws.items()}
    out["mu_particles"] = _mean(mu, w)
    for k, m in pred.items():
        out[f"mu_{k}"] = _mean(m, w)
        out[f"rms_{k}"] = float(np.sqrt(np.average((m - mu) ** 2, weights=w)))
    for lo, hi in DEPTH_BANDS:
        s = (hd >= lo) & (hd < hi)
        band = {"h_per_d": [lo, None if math.isinf(hi) else hi], "cells": int(s.sum()),
                "mass_share": float(w[s].sum() / w.sum()), "mu_particles": _mean(mu[s], w[s])}
        for k, m in pred.items():
            band[f"mu_{k}"] = _mean(m[s], w[s])
        out["bands"].append(band)
    return out


def _figure(cases: list, laws: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from granjet.atomic import atomic_path

    edges = np.array(BINS_PER_D)
    fig, axes = plt.subplots(1, len(cases), figsize=(4.2 * len(cases), 3.8), sharey=True,
                             squeeze=False)
    for ax, (c, role) in zip(axes[0], cases, strict=True):
        mid, mp, mp_se = [], [], []
        ml = {k: [] for k in laws}
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            s = (c["hd"] >= lo) & (c["hd"] < hi)
            if s.sum() < 5:
                continue
            w = c["w"][s]
            m = np.average(c["mu"][s], weights=w)
            mid.append(0.5 * (lo + hi))
            mp.append(m)
            mp_se.append(np.sqrt(np.average((c["mu"][s] - m) ** 2, weights=w) / s.sum()))
            for k, t in laws.items():
                ml[k].append(np.average(law_mu(t, c["hd"][s], c["fr"][s]), weights=w))
        ax.errorbar(mid, mp, yerr=mp_se, fmt="ko", ms=4, label="particles (mu_eff)")
        for (k, v), st in zip(ml.items(), ("C0-", "C3--"), strict=False):
            ax.plot(mid, v, st, label=f"law: {k}")
        ax.axhline(math.tan(math.radians(c["inclination_deg"])), color="0.6", lw=0.8,
                   label="tan(zeta)")
        ax.set_title(f"{c['name']} ({role})", fontsize=9)
        ax.set_xlabel("h / d")
    axes[0, 0].set_ylabel("basal friction mu (mass-weighted, same cells)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def run(args) -> dict:
    from granjet.atomic import atomic_open

    t0 = time.perf_counter()
    cpath = _closure_path(args.closure)
    try:
        closure = json.loads(cpath.read_text())
    except (OSError, ValueError) as e:
        raise ConfigError(f"--closure {str(cpath)!r} is not a readable closure JSON: {e}") from e
    if closure.get("law") != "weinhart2012":
        raise ConfigError(f"--closure {str(cpath)!r}: law = {closure.get('law')!r} is not "
                          "'weinhart2012' (studies/closure.py)")
    chute = chute_points(closure)
    train = sheet_cells(Path(args.train))
    held = [sheet_cells(Path(p)) for p in args.held_out]
    theta0 = closure_theta(closure)
    theta, se = fit(chute, train, theta0)
    laws = {"calibrated": theta0, "thin": theta}
    q = closure["params"]
    A = float(q["A"])
    params = {"delta1_deg": math.degrees(math.atan(theta[0])),
              "delta2_deg": math.degrees(math.atan(theta[1])), "A": A, "beta": theta[2] * A,
              "gamma": float(theta[3]), "d_m": float(q["d_m"]), "L_m": A * float(q["d_m"])}
    law_file = {"law": "weinhart2012", "species": closure["species"], "params": params,
                "fitted_to": {"chute_points": int(len(chute)), "closure": str(args.closure or
                              "swe/data/closure.json"), "sheet_of": str(args.train),
                              "sheet_cells": int(len(train["hd"]))},
                "valid": "h / d 0.5-31, Fr 0.2-5: the chute flows' 5-31 d (Fr <= 3.1) and the "
                         "sheet's cells"}
    chute_res = {k: float(np.sqrt(np.mean((law_mu(t, chute[:, 0], chute[:, 1])
                                           - chute[:, 2]) ** 2))) for k, t in laws.items()}
    res = {"law": params, "standard_errors": {
               "tan_delta1": float(se[0]), "tan_delta2": float(se[1]),
               "beta_over_A": float(se[2]), "gamma": float(se[3]),
               "note": "independent-residual errors; the sheet's cells are correlated over the "
                       "kernel width, so these are lower bounds"},
           "calibrated_law": {"delta1_deg": q["delta1_deg"], "delta2_deg": q["delta2_deg"],
                              "beta": q["beta"], "gamma": q["gamma"], "A": A},
           "chute_rms_mu": chute_res,
           "held_out_chute": {k: held_out_chute(closure, t) for k, t in laws.items()},
           "cases": {c["name"]: dict(score(c, laws), role=role) for c, role in
                     [(train, "train")] + [(h, "held out") for h in held]},
           "selection": {"h_min_per_d": H_MIN_PER_D, "fr_min": FR_MIN,
                         "footprint": "compare.budget.impact_zone (nozzle radius)"}}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _figure([(train, "train")] + [(h, "held out") for h in held], laws,
            out / "thin_friction.png")
    res["wall_s"] = time.perf_counter() - t0
    for name, obj in (("thin_friction.json", law_file), ("thin_friction_details.json", res)):
        with atomic_open(out / name, "w") as fh:
            json.dump(obj, fh, indent=1)
            fh.write("\n")
    return res


def _num(v) -> str:
    return f"{v:7.3f}" if v is not None else "      -"


def print_table(res) -> None:
    law = res["law"]
    print(f"thin-flow law: delta1 {law['delta1_deg']:.2f} deg, delta2 {law['delta2_deg']:.2f} deg, "
          f"beta {law['beta']:.4f}, gamma {law['gamma']:.3f}, A {law['A']:.3f} (calibrated: "
          f"{res['calibrated_law']['delta1_deg']:.2f}, {res['calibrated_law']['delta2_deg']:.2f} "
          f"deg, beta {res['calibrated_law']['beta']:.4f}, gamma "
          f"{res['calibrated_law']['gamma']:.3f})")
    print(f"chute flows, RMS mu residual: calibrated {res['chute_rms_mu']['calibrated']:.4f}, "
          f"thin {res['chute_rms_mu']['thin']:.4f}")
    for k, rows in res["held_out_chute"].items():
        print(f"held-out chute flows, u error of the {k} law: " + ", ".join(
            f"{r['zeta_deg']:g} deg {r['h_per_d']:.1f} d {100 * r['rel_error']:+.1f} %"
            for r in rows))
    print(f"{'case':16s} {'role':9s} {'band h/d':9s} {'cells':>6s} {'mu DPM':>7s} "
          f"{'calib.':>7s} {'thin':>7s}")
    for name, c in res["cases"].items():
        rows = [("all", c["cells"], c["mu_particles"], c["mu_calibrated"], c["mu_thin"])]
        rows += [(f"{b['h_per_d'][0]:g}-{b['h_per_d'][1] or 'inf'}", b["cells"],
                  b["mu_particles"], b["mu_calibrated"], b["mu_thin"]) for b in c["bands"]]
        for band, n, a, b, t in rows:
            print(f"{name:16s} {c['role']:9s} {band:9s} {n:6d} {_num(a)} {_num(b)} {_num(t)}")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="granjet thin-friction", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("train", metavar="TRAIN",
                    help="reference folder whose sheet the law is fitted to (with the chute "
                         "flows)")
    ap.add_argument("--held-out", nargs="*", default=[], metavar="REF",
                    help="reference folders scored but not fitted (default: none)")
    ap.add_argument("--closure", default=None,
                    help="the chute calibration's closure.json (default: the shipped one, "
                         "swe/data/closure.json)")
    ap.add_argument("--out", default="results/thin-friction",
                    help="output folder (default: %(default)s)")
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        res = run(args)
    except (ValueError, GranjetError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print_table(res)
    print(f"wrote {args.out}: thin_friction.json, thin_friction_details.json, "
          f"thin_friction.png in {res['wall_s']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
