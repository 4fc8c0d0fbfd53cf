"""The ``granjet`` command line (studies/cli.py): every job is a subcommand, ``--help`` is complete
and runs nothing, bad arguments exit with status 2, and no default writes over a committed
reference folder."""
from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from studies import cli
from tests.cli_helpers import benchmark_names, option_problems, probe_benchmarks

ROOT = Path(__file__).resolve().parents[1]
JOBS = ("dpm", "demo", "swe", "compare", "study", "report", "closure", "closure-jet",
        "thesis-reference", "funnel-flux", "budget", "predict", "bench")
"""What a user runs: a DPM jet (and its resume), shallow-flow jets, coarse-grain and compare,
the study, the report, the closure, the thesis reference, the benchmarks."""
LEAD_OWNED: set = set()
"""Parsers exempt from the --help completeness check (none: every parser is complete)."""


@pytest.fixture(scope="module")
def tree():
    return cli.tree()


def test_top_level_help_lists_every_job(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for name in JOBS:
        assert re.search(rf"^    {re.escape(name)}\b", out, re.M), f"{name} not in granjet --help"
    for c in cli.available():
        assert re.search(rf"^    {re.escape(c.name)}\b", out, re.M), c.name


def test_top_level_help_imports_no_solver():
    """granjet --help is fast: no subcommand module (hence no numba) is imported."""
    code = ("import sys, contextlib, io\nfrom studies import cli\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    try:\n        cli.main(['--help'])\n    except SystemExit:\n        pass\n"
            "print(sorted(m for m in ('numba', 'dpm', 'swe', 'compare', 'xarray', 'dask') "
            "if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_the_console_script_is_the_top_level_parser():
    import tomllib
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["granjet"] == "studies.cli:main"


def test_dpm_group_takes_its_subcommands_from_dpm_cli(tree):
    from dpm.cli import build_parser

    ours = {path[1] for path in tree if path[0] == "dpm" and len(path) == 2}
    theirs = {path[1] for path, _ in cli.walk(build_parser()) if len(path) == 2}
    assert ours == theirs and {"run", "resume", "plot", "check", "presets"} <= ours


def test_every_subcommand_help_is_complete(tree):
    bad = []
    for path, p in tree.items():
        if path in LEAD_OWNED:
            continue
        bad += option_problems(p)
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("path", [p for p in cli.tree()], ids=" ".join)
def test_help_exits_0_and_runs_nothing(path, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        cli.main([*path, "--help"])
    assert e.value.code == 0
    assert "usage:" in capsys.readouterr().out
    assert list(tmp_path.iterdir()) == []          # nothing written where it ran


@pytest.mark.parametrize("path", [p for p in cli.tree()], ids=" ".join)
def test_bad_arguments_exit_2(path, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        cli.main([*path, "--no-such-option"])
    assert e.value.code == 2
    assert "error" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_unknown_command_and_missing_command_exit_2(capsys):
    for argv in (["no-such-command"], []):
        with pytest.raises(SystemExit) as e:
            cli.main(argv)
        assert e.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_no_default_writes_into_a_committed_folder(tree):
    """A path default never points into reference/ (or docs/, or a package): writing over a
    committed folder takes naming it."""
    committed = [ROOT / d for d in ("reference", "docs", "granjet", "dpm", "swe", "compare",
                                    "studies", "tests", "benchmarks")]
    bad = []
    for path, p in tree.items():
        for a in p._actions:
            d = a.default
            if isinstance(d, (str, Path)) and ("/" in str(d) or isinstance(d, Path)):
                where = (ROOT / d).resolve()
                if any(where == c or c in where.parents for c in committed):
                    bad.append(f"granjet {' '.join(path)} {a.option_strings}: default {d}")
    assert not bad, "\n".join(bad)


def test_thesis_reference_interim_default_is_not_the_committed_reference(tree):
    from studies.thesis_reference import with_defaults
    p = tree[("thesis-reference",)]
    a = with_defaults(p.parse_args(["--interim"]))
    assert a.out.resolve() != (ROOT / "reference" / "thesis-steady").resolve()
    a = with_defaults(p.parse_args(["--preset", "thesis-29deg"]))
    assert (a.run_dir, a.out) == (Path("runs/thesis-29deg"), Path("results/thesis-29deg"))


def test_budget_is_registered_where_its_module_exists():
    import importlib.util
    there = importlib.util.find_spec("studies.budget") is not None
    assert (cli.find("budget") is not None) == there


# --- benchmarks (scripts of the source tree, run by `granjet bench NAME`) -----------------

def test_bench_lists_every_benchmark_script(capsys):
    names = set(benchmark_names()) - {"pyclaw_dambreak"}
    assert set(cli.benchmarks()) == names and {"chute", "swe_vs_pyclaw", "peers"} <= names
    assert all(cli.benchmarks().values())                    # each with its one-line summary
    with pytest.raises(SystemExit):
        cli.main(["bench", "--help"])
    out = capsys.readouterr().out
    assert all(re.search(rf"^  {n}\b", out, re.M) for n in names)
    assert not (ROOT / "benchmarks" / "swe.py").exists()     # would shadow the swe package


def test_benchmark_help_is_complete_and_runs_nothing(tmp_path):
    names = benchmark_names()
    got = probe_benchmarks({"modules": names, "run_help": names}, tmp_path)
    bad = [line for n in names for line in got["problems"][n]]
    assert not bad, "\n".join(bad)
    assert got["help_rc"] == {n: 0 for n in names}
    # --help installed no peer and built no benchmark state
    assert not (tmp_path / "peers").exists() and not (tmp_path / "bench").exists()


def test_bench_passes_bad_arguments_on_with_status_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "studies.cli", "bench", "fixed_cost", "--nope"],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and "unrecognized arguments" in r.stderr
    with pytest.raises(SystemExit) as e:
        cli.main(["bench", "no-such-benchmark"])
    assert e.value.code == 2


def test_every_benchmark_prints_the_machine():
    """Each benchmark's figures come with the machine they were measured on."""
    bad = [n for n in benchmark_names() if n not in ("peers", "pyclaw_dambreak")
           and "machine_line(" not in (ROOT / "benchmarks" / f"{n}.py").read_text()]
    assert not bad, f"benchmarks that do not print benchmarks/machine.py's line: {bad}"


def test_machine_line_names_cpu_cores_and_threads(tmp_path):
    code = "import machine; print(machine.machine_line(threads=3))"
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT / "benchmarks",
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    line = r.stdout.strip()
    assert re.match(r'machine: cpu="[^"]+" cores=\d+ logical_cpus=\d+ usable_cpus=\d+ ', line)
    assert "threads=3" in line


def test_cli_reference_is_generated_from_the_parsers():
    """docs/cli.md is what the parsers print (regenerate: python -m studies.cli --reference)."""
    want = cli.reference_markdown()
    have = (ROOT / "docs" / "cli.md").read_text()
    assert have == want, ("docs/cli.md is out of date: python -m studies.cli --reference > "
                          "docs/cli.md")


def test_parsers_are_argparse(tree):
    assert all(isinstance(p, argparse.ArgumentParser) for p in tree.values())
    json.dumps([list(k) for k in tree])          # the paths are plain strings
