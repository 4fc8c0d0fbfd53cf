"""The ``granjet`` command line: one program with a subcommand for every job.

    granjet COMMAND [ARGS ...]
    granjet COMMAND --help            # every option, its default and an example; runs nothing

Each subcommand is a module with ``build_parser()`` (an ``argparse.ArgumentParser``) and
``main(argv) -> int``; :data:`COMMANDS` maps the names to the modules, which are imported only
when their command runs, so ``granjet --help`` starts no solver. Bad arguments exit with status
2 (argparse's convention), a failed run with 1. The ``python studies/X.py`` and ``python -m
package.module`` forms of the same modules stay as aliases.

To add a command, add one :class:`Command` line to :data:`COMMANDS` (a command whose module is
missing from the installation is left out of the list, e.g. ``budget`` before it exists).
"""
from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

PROG = "granjet"


@dataclass(frozen=True)
class Command:
    """One subcommand: ``granjet NAME ...`` runs ``MODULE.main(argv)``.

    name: the subcommand; module: the module that holds ``build_parser()`` and ``main(argv)``;
    summary: the line ``granjet --help`` shows; group: a module whose own parser has a first
    level named ``name`` (dpm/cli.py's ``granjet dpm ...``), so the name is passed on with the
    arguments; optional: the command is listed only where its module is installed.
    """
    name: str
    module: str
    summary: str
    group: bool = False
    optional: bool = False


COMMANDS = (
    Command("dpm", "dpm.cli", "the DPM jet: run, resume, plot, check a configuration, list the "
            "presets, export to LAMMPS (granjet dpm --help)", group=True),
    Command("demo", "dpm.demo", "a small DPM demo: beads poured on a rough inclined chute"),
    Command("swe", "studies.swe_jet", "shallow-flow jets to a steady state (the thesis cases, "
            "or the jets of DPM runs)"),
    Command("compare", "compare.cli", "coarse-grain a DPM run, measure it (and a shallow-flow "
            "run) with the same metrics, plot top views"),
    Command("study", "studies.phase_diagram", "the phase-diagram sweep of both models on Dask, "
            "then the report"),
    Command("report", "studies.report", "rebuild a sweep's (or a closure run's) report from "
            "its saved results"),
    Command("closure", "studies.closure", "calibrate the shallow-flow friction law from steady "
            "DPM chute flows"),
    Command("closure-jet", "studies.closure_jet", "the shallow-flow jet with each friction "
            "law, side by side"),
    Command("thesis-reference", "studies.thesis_reference", "run the thesis-scale DPM jet and "
            "reduce it to a reference folder"),
    Command("funnel-flux", "studies.funnel_flux", "what limits the jet's flux: the funnel "
            "alone, insertion variants"),
    Command("budget", "studies.budget", "the particles' momentum budget, term by term, beside "
            "the shallow-flow model's terms"),
    Command("predict", "studies.predict", "each DPM case against its matched shallow flow for "
            "every model variant, scored"),
    Command("thin-friction", "studies.thin_friction", "refit the friction law to the chute "
            "flows and a DPM jet's thin sheet"),
)
"""Every subcommand but ``bench`` (benchmarks are scripts of the source tree, below)."""

NOT_BENCHMARKS = {"conftest", "machine", "pyclaw_dambreak"}
"""Scripts of benchmarks/ that are not benchmarks: pytest's hooks, the machine line, the PyClaw
peer's own script (run by swe_vs_pyclaw in PyClaw's environment)."""

ROOT = Path(__file__).resolve().parent.parent


def available() -> list[Command]:
    """The commands whose module this installation holds (no module is imported)."""
    return [c for c in COMMANDS
            if not c.optional or importlib.util.find_spec(c.module) is not None]


def find(name: str) -> Command | None:
    return next((c for c in available() if c.name == name), None)


def benchmarks() -> dict[str, str]:
    """{NAME: the start of its docstring} of the source tree's benchmarks/NAME.py (read, not
    imported); {} without a source tree."""
    d = benchmarks_dir()
    if d is None:
        return {}
    out = {}
    for path in sorted(d.glob("*.py")):
        if path.stem in NOT_BENCHMARKS or path.stem.startswith("test_"):
            continue
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
        first = " ".join(doc.strip().split("\n\n")[0].split()).rstrip(".")
        out[path.stem] = first if len(first) <= 80 else first[:first.rfind(" ", 0, 77)] + " ..."
    return out


def benchmarks_dir() -> Path | None:
    """The source tree's ``benchmarks/`` (beside the installed packages of an editable install,
    or in the current directory), or None."""
    for d in (ROOT / "benchmarks", Path.cwd() / "benchmarks"):
        if (d / "peers.py").is_file():
            return d
    return None


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("granjet")
    except PackageNotFoundError:         # pragma: no cover - run from a bare source tree
        return "(not installed)"


def _formatter(prog):
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=28)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser: a subcommand per job, each with its one-line summary. The
    subcommands' own options belong to their modules' parsers (:func:`subparser`)."""
    p = argparse.ArgumentParser(
        prog=PROG, formatter_class=_formatter,
        description="A granular jet on an inclined plane, simulated particle by particle (DPM) "
                    "and depth-averaged (shallow flow), compared on one grid.",
        epilog="Each command's own options: granjet COMMAND --help (it runs nothing).\n\n"
               "examples:\n"
               "  granjet dpm run --preset quick --out runs/quick\n"
               "  granjet compare runs/quick --out runs/quick_cmp\n"
               "  granjet study                      # the default sweep and its report\n"
               "  granjet bench chute --vs-lammps    # a benchmark of the source tree")
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}",
                   help="print the installed version and exit")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for c in available():
        sub.add_parser(c.name, help=c.summary, add_help=False)
    sub.add_parser("bench", help="run a benchmark of the source tree: granjet bench NAME "
                   "[ARGS] (granjet bench --help lists them)", add_help=False)
    return p


def subparser(name: str) -> argparse.ArgumentParser:
    """The parser of ``granjet NAME`` (imports its module). For a group (``dpm``) the parser
    is the module's whole tree, whose first level is NAME."""
    c = find(name)
    if c is None:
        raise KeyError(name)
    mod = importlib.import_module(c.module)
    if hasattr(mod, "build_parser"):
        return mod.build_parser()
    return _parser_built_by(mod.main)


class _ParsedError(Exception):
    def __init__(self, parser):
        self.parser = parser


def _parser_built_by(main) -> argparse.ArgumentParser:
    """The parser a module's ``main(argv)`` builds, for a module without ``build_parser()``:
    its first ``parse_args`` call is stopped before anything runs."""
    original = argparse.ArgumentParser.parse_args

    def stop(self, *args, **kwargs):
        raise _ParsedError(self)

    argparse.ArgumentParser.parse_args = stop
    try:
        main([])
    except _ParsedError as p:
        return p.parser
    finally:
        argparse.ArgumentParser.parse_args = original
    raise TypeError(f"{main.__module__}.main built no argparse parser")


def bench_parser() -> argparse.ArgumentParser:
    found = benchmarks()
    listing = ("\n".join(f"  {k:15s} {v}" for k, v in found.items()) if found else
               "  (none here: the benchmarks are scripts of the source tree)")
    p = argparse.ArgumentParser(
        prog=f"{PROG} bench", formatter_class=_formatter,
        description="Run benchmarks/NAME.py of the source tree (a clone of the repository) "
                    "with ARGS; `granjet bench NAME --help` shows its options. The "
                    "benchmarks are not installed with the package.",
        epilog="benchmarks:\n" + listing
               + "\n\nexample:\n  granjet bench chute --steps 3000 --threads 1 --vs-lammps")
    p.add_argument("name", metavar="NAME", help="the benchmark (listed below)")
    p.add_argument("args", nargs=argparse.REMAINDER, metavar="ARGS",
                   help="its arguments (see granjet bench NAME --help)")
    return p


_HELPS = r"""
import importlib, json, sys
out = {}
for name in sys.argv[1:]:
    p = importlib.import_module(name).build_parser()
    p.prog = f"python benchmarks/{name}.py"
    out[name] = p.format_help()
print(json.dumps(out))
"""


def benchmark_helps() -> dict[str, str]:
    """{name: --help} of the benchmarks of the source tree (each imported in a process whose
    working directory is benchmarks/, as when it runs); {} without a source tree."""
    d = benchmarks_dir()
    if d is None:
        return {}
    r = subprocess.run([sys.executable, "-c", _HELPS, *benchmarks()], cwd=d, capture_output=True,
                       text=True, env=dict(os.environ, COLUMNS=os.environ.get("COLUMNS", "100")))
    if r.returncode != 0:
        raise RuntimeError(f"the benchmarks' parsers failed:\n{r.stderr}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def run_bench(argv: list[str]) -> int:
    p = bench_parser()
    a = p.parse_args(argv)
    d = benchmarks_dir()
    if d is None:
        print(f"{PROG} bench: error: no benchmarks/ folder here: the benchmarks are scripts of "
              "the source tree; run this from a clone of the repository", file=sys.stderr)
        return 2
    if a.name not in benchmarks():
        p.error(f"argument NAME: invalid choice: {a.name!r} (choose from "
                f"{', '.join(benchmarks())})")
    # a script of its own folder (it imports its neighbours, e.g. peers.py, by name)
    return subprocess.call([sys.executable, str(d / f"{a.name}.py"), *a.args])


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0].startswith("-"):
        parser.parse_args(argv[:1])      # --help, --version; no command: usage, exit 2
        return 2                         # pragma: no cover
    name, rest = argv[0], argv[1:]
    if name == "bench":
        return run_bench(rest)
    c = find(name)
    if c is None:
        parser.parse_args([name])        # argparse's own message and exit status 2
        return 2                         # pragma: no cover
    mod = importlib.import_module(c.module)
    rc = mod.main([name, *rest] if c.group else rest)
    return int(rc or 0)


def walk(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """(command path, parser) of a parser and of every subparser below it, depth first."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sp in action.choices.items():
                yield from walk(sp, path + (name,))


def tree() -> dict[tuple[str, ...], argparse.ArgumentParser]:
    """{("dpm", "run"): parser, ("study",): parser, ...}: every command's parser (imports
    every module; for the CLI reference and its tests)."""
    out = {}
    for c in available():
        sp = subparser(c.name)
        for path, p in walk(sp):
            if c.group:
                if path and path[0] == c.name:
                    out[path] = p
            else:
                out[(c.name,) + path] = p
    out[("bench",)] = bench_parser()
    return out


def reference_markdown() -> str:
    """docs/cli.md: every command's --help, generated from the parsers (COLUMNS=100)."""
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"
    try:
        parts = ["# Command-line reference", "",
                 "Generated from the parsers by `python -m studies.cli --reference > docs/cli.md`"
                 "; `tests/test_docs.py` fails when it is out of date. Every command is "
                 "`granjet COMMAND ...` (`granjet` is installed by `pip install -e .`); the "
                 "modules' own forms (`python studies/phase_diagram.py`, `python -m compare`, "
                 "...) take the same arguments.", "",
                 "## granjet", "", "```text", build_parser().format_help().rstrip(), "```", ""]
        for path, p in tree().items():
            parts += [f"## granjet {' '.join(path)}", "", "```text",
                      p.format_help().rstrip(), "```", ""]
        for name, text in benchmark_helps().items():
            parts += [f"## granjet bench {name}", "",
                      f"The same as `python benchmarks/{name}.py`.", "", "```text",
                      text.rstrip(), "```", ""]
        return "\n".join(parts)
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old


if __name__ == "__main__":
    if sys.argv[1:] == ["--reference"]:
        print(reference_markdown(), end="")
        raise SystemExit(0)
    raise SystemExit(main())
