"""The shallow-flow jet with the calibrated friction law beside the illustrative one: the
matched jets of DPM runs (``swe.from_dpm``), one run per law, pictures and one line each
(studies/swe_jet.py's ``run_case``).

    granjet closure-jet [--from-dpm RUN_DIR ...] [--laws illustrative closure]
        [--out out/closure_jet] [--cell-size 2e-3] [--t-end 3]

(``python -m studies.closure_jet`` is the same command.) Laws by name from
``swe.jet.FRICTION_LAWS`` ("closure": the calibrated law, "illustrative": the hand-picked
set, and the others there). Default jets: the three synthetic thesis-like DPM inputs of
tests/swe/data (23, 26.7 and 28 deg; in the source tree).
"""
from __future__ import annotations

import argparse
import importlib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_JETS = tuple(ROOT / "tests" / "swe" / "data" / f"thesis_like_{z}"
                     for z in ("23deg", "26.7deg", "28deg"))


EXAMPLES = """examples:
  granjet closure-jet --out runs/closure-jet
  granjet closure-jet --from-dpm runs/quick --laws closure --out runs/closure-jet-quick"""


def build_parser() -> argparse.ArgumentParser:
    laws = sorted(importlib.import_module("swe.jet").FRICTION_LAWS)
    p = argparse.ArgumentParser(prog="granjet closure-jet", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=EXAMPLES)
    p.add_argument("--from-dpm", nargs="+", type=Path, default=list(DEFAULT_JETS),
                   metavar="RUN_DIR", help="DPM run directories / reference folders whose jets "
                   "are run (default: the three thesis-like inputs of tests/swe/data)")
    p.add_argument("--laws", nargs="+", default=["closure", "illustrative"], choices=laws,
                   help="the friction laws (swe.jet.FRICTION_LAWS) to run each jet with "
                        "(default: closure illustrative)")
    p.add_argument("--out", type=Path, default=Path("out/closure_jet"),
                   help="output folder (default %(default)s)")
    p.add_argument("--cell-size", type=float, default=2e-3,
                   help="grid spacing [m] (default %(default)s)")
    p.add_argument("--t-end", type=float, default=3.0,
                   help="longest simulated time [s] (default %(default)s)")
    p.add_argument("--steady-tol", type=float, default=0.02,
                   help="steady tolerance [1/s], as granjet swe (default %(default)s)")
    return p


def main(argv=None) -> int:
    p = build_parser()
    a = p.parse_args(argv)
    import swe
    from studies.swe_jet import run_case

    J = importlib.import_module("swe.jet")
    # the laws calibrated on our particles by name: from_dpm makes them of the run's particles
    laws = {k: (k if k in J.CALIBRATED else v) for k, v in J.FRICTION_LAWS.items()}
    a.out.mkdir(parents=True, exist_ok=True)
    for d in a.from_dpm:
        for law in a.laws:
            sc = swe.from_dpm(d, cell_size_m=a.cell_size, friction=laws[law])
            run_case(f"{d.name}_{law}", sc, a.out, a.t_end, a.steady_tol)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
