"""The layers import downward only, nothing edits sys.path, nothing reaches outside the repo.

    python -m tests.test_layers          # prints the import graph and every finding

The graph is drawn from the source with ``ast`` (imports at module level and inside
functions, relative imports resolved, ``importlib.import_module("...")`` with a literal name
included), not by importing anything. Allowed arrows (docs/design.md, "Layers"):

    granjet  -> nothing of ours (numpy / xarray only)
    dpm      -> granjet
    swe      -> granjet
    compare  -> granjet, dpm
    studies  -> granjet, dpm, swe, compare

No package imports ``tests`` or ``benchmarks``; those two may import anything and are not
checked for direction. Every .py file of the repo is checked for sys.path edits, and code and
docs for references to the workspace outside the repository.
"""
from __future__ import annotations

import ast
import re
import sys
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PACKAGES = ("granjet", "dpm", "swe", "compare", "studies")
OURS = PACKAGES + ("tests", "benchmarks")
ALLOWED = {
    "granjet": set(),
    "dpm": {"granjet"},
    "swe": {"granjet"},
    "compare": {"granjet", "dpm"},
    "studies": {"granjet", "dpm", "swe", "compare"},
}

# folders that hold no source of ours: caches, build output, run output
SKIP_DIRS = {"__pycache__", "build", "dist", "results", "out", "runs", "node_modules"}
TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".cfg", ".ini", ".sh", ".rst", ".yml", ".yaml"}
# the workspace folder beside the checkout, and the design card that lives there; written in
# pieces so that this file does not match itself
WORKSPACE = "sha" + "red"
OUTSIDE = [re.compile(p) for p in (r"\.\./" + WORKSPACE, WORKSPACE + "/peers", "DESIGN" + r"\.md")]


def repo_files(root: Path, suffixes: set[str]) -> Iterator[Path]:
    """Files of the repository below ``root`` with one of ``suffixes`` (``""``: no suffix),
    skipping hidden folders other than ``.ci``, the folders in SKIP_DIRS and virtual
    environments (a folder with a ``pyvenv.cfg``: a user's ``python -m venv venv`` in the
    checkout holds installed packages, not the project's code)."""
    venvs = {cfg.parent.relative_to(root).parts for cfg in root.rglob("pyvenv.cfg")}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root).parts
        if any((p.startswith(".") and p != ".ci") or p in SKIP_DIRS or p.endswith(".egg-info")
               for p in rel[:-1]):
            continue
        if any(rel[:len(v)] == v for v in venvs):
            continue
        if path.is_file() and path.suffix in suffixes:
            yield path


def _module_parts(path: Path, root: Path) -> list[str]:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return parts[:-1] if parts[-1] == "__init__" else parts


def imported_modules(path: Path, root: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) for every import in ``path``, relative ones resolved
    against the file's place under ``root``. A relative import that climbs above the top
    package is returned as ``"<beyond top>"``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    parts = _module_parts(path, root)
    package = parts if path.name == "__init__.py" else parts[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                found.append((node.lineno, node.module or ""))
                continue
            up = node.level - 1
            if up >= len(package):
                found.append((node.lineno, "<beyond top>"))
                continue
            base = package[:len(package) - up]
            if node.module:
                found.append((node.lineno, ".".join(base + [node.module])))
            else:                                   # from . import a, b: each is a module
                found += [(node.lineno, ".".join(base + [a.name])) for a in node.names]
        elif (isinstance(node, ast.Call) and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
              and _call_name(node.func) in ("importlib.import_module", "import_module",
                                            "__import__")):
            found.append((node.lineno, node.args[0].value))
    return found


def _call_name(func: ast.expr) -> str:
    if isinstance(func, ast.Name):
        return func.id
    if isinstance(func, ast.Attribute) and isinstance(func.value, ast.Name):
        return f"{func.value.id}.{func.attr}"
    return ""


def import_graph(root: Path = ROOT) -> dict[str, dict[str, list[str]]]:
    """{package: {imported package of ours: ["file:line", ...]}} over PACKAGES."""
    graph: dict[str, dict[str, list[str]]] = {p: {} for p in PACKAGES}
    for pkg in PACKAGES:
        if not (root / pkg).is_dir():
            continue
        for path in repo_files(root / pkg, {".py"}):
            for line, mod in imported_modules(path, root):
                top = mod.split(".")[0]
                if top == "<beyond top>" or (top in OURS and top != pkg):
                    where = f"{path.relative_to(root)}:{line}"
                    graph[pkg].setdefault(top, []).append(where)
    return graph


def layer_violations(root: Path = ROOT) -> list[str]:
    """One line per import that points sideways or up."""
    bad = []
    for pkg, deps in import_graph(root).items():
        for dep, where in sorted(deps.items()):
            if dep not in ALLOWED[pkg]:
                bad += [f"{w}: {pkg} imports {dep} (allowed: {sorted(ALLOWED[pkg]) or 'none'})"
                        for w in where]
    return bad


def _is_sys_path(node: ast.expr) -> bool:
    return (isinstance(node, ast.Attribute) and node.attr == "path"
            and isinstance(node.value, ast.Name) and node.value.id == "sys")


def sys_path_edits(root: Path = ROOT) -> list[str]:
    """Every place a .py file changes the import path: a call on sys.path (insert, append,
    extend, ...), an assignment to it or to an item of it, ``from sys import path``, or
    ``site.addsitedir``."""
    bad = []
    for path in repo_files(root, {".py"}):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            hit = False
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                hit = _is_sys_path(node.func.value) or _call_name(node.func) == "site.addsitedir"
            elif isinstance(node, (ast.Assign, ast.AugAssign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                hit = any(_is_sys_path(t) or (isinstance(t, ast.Subscript)
                                              and _is_sys_path(t.value)) for t in targets)
            elif isinstance(node, ast.ImportFrom) and node.module == "sys":
                hit = any(a.name == "path" for a in node.names)
            if hit:
                bad.append(f"{path.relative_to(root)}:{node.lineno}: edits sys.path")
    return bad


def outside_references(root: Path = ROOT) -> list[str]:
    """Every line of code or docs that names the workspace outside the repository, and every
    .py string constant that is exactly that folder's name (a path built piece by piece)."""
    bad = []
    files = sorted([*repo_files(root, TEXT_SUFFIXES), *repo_files(root / ".ci", {""})])
    for path in files:
        text = path.read_text(encoding="utf-8", errors="replace")
        for n, line in enumerate(text.splitlines(), 1):
            hits = [pat.pattern for pat in OUTSIDE if pat.search(line)]
            if hits:                                        # one finding per line
                bad.append(f"{path.relative_to(root)}:{n}: {hits[0]!r} in {line.strip()!r}")
        if path.suffix == ".py":
            for node in ast.walk(ast.parse(text, filename=str(path))):
                if isinstance(node, ast.Constant) and node.value == WORKSPACE:
                    bad.append(f"{path.relative_to(root)}:{node.lineno}: path part {WORKSPACE!r}")
    return bad


# --- the repository itself ---------------------------------------------------------------

def test_imports_point_downward():
    bad = layer_violations()
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_nothing_edits_sys_path():
    bad = sys_path_edits()
    assert not bad, "\n".join(bad)


def test_nothing_refers_outside_the_repository():
    bad = outside_references()
    assert not bad, "\n".join(bad)


# --- the checks themselves, on small trees that break each rule once ---------------------

def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        p = tmp_path / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir(exist_ok=True)
        (tmp_path / pkg / "__init__.py").touch()
    return tmp_path


def test_a_clean_tree_passes(tmp_path):
    root = _tree(tmp_path, {
        "granjet/fields.py": "import numpy as np\nimport xarray\n",
        "dpm/io/__init__.py": "from granjet import atomic\nfrom . import native\n",
        "dpm/io/native.py": "from ..species import Species\n",
        "swe/solver.py": "from granjet.fields import make_fields\n",
        "compare/cg.py": "from dpm.io import read\nimport granjet\n",
        "studies/run.py": "import swe, compare, dpm\nfrom compare import cg\n",
        "studies/sub/x.py": "from ..run import f\nfrom . import y\n",     # stays in studies
        "benchmarks/x.py": "import studies, dpm, swe\n",
        "tests/t.py": "from studies import run\n",
        "docs/a.md": "See docs/design.md.\n",
    })
    assert layer_violations(root) == []
    assert sys_path_edits(root) == []
    assert outside_references(root) == []
    assert import_graph(root)["compare"] == {"dpm": ["compare/cg.py:1"],
                                             "granjet": ["compare/cg.py:2"]}


def test_each_kind_of_upward_import_is_found(tmp_path):
    root = _tree(tmp_path, {
        "granjet/errors.py": "import dpm\n",                                  # leaf imports up
        "swe/a.py": "def f():\n    from compare.fields import x\n",          # inside a function
        "swe/b.py": "import numpy\nimport dpm.io as dio\n",                 # indirect via alias
        "dpm/c.py": "import importlib\nm = importlib.import_module('studies.cases')\n",
        "dpm/d.py": "from tests.dpm import conftest\n",                      # package imports tests
        "compare/e.py": "from .. import x\n",                                # above the top
    })
    bad = layer_violations(root)
    assert sorted(b.split(":")[0] for b in bad) == [
        "compare/e.py", "dpm/c.py", "dpm/d.py", "granjet/errors.py", "swe/a.py", "swe/b.py"]
    assert "swe/a.py:2: swe imports compare" in "\n".join(bad)
    assert "swe/b.py:2: swe imports dpm" in "\n".join(bad)


def test_every_kind_of_sys_path_edit_is_found(tmp_path):
    root = _tree(tmp_path, {
        "benchmarks/a.py": "import sys\nsys.path.insert(0, '.')\n",
        "studies/b.py": "import sys\ndef f():\n    sys.path.append('..')\n",
        "tests/c.py": "import sys\nsys.path = ['x'] + sys.path\n",
        "tests/d.py": "import sys\nsys.path[0:0] = ['x']\n",
        "tests/e.py": "from sys import path\n",
        "tests/f.py": "import site\nsite.addsitedir('x')\n",
        "tests/ok.py": "import sys\nprint(sys.path[0], len(sys.path))\n",
    })
    assert [b.split(":")[0] for b in sys_path_edits(root)] == [
        "benchmarks/a.py", "studies/b.py", "tests/c.py", "tests/d.py", "tests/e.py",
        "tests/f.py"]


def test_a_virtual_environment_in_the_checkout_is_not_the_repository(tmp_path):
    files = {"venv/lib/site-packages/pkg/a.py": "import sys\nsys.path.insert(0, '.')\n",
             "venv/lib/site-packages/pkg/b.md": "../" + WORKSPACE + "/peers\n"}
    root = _tree(tmp_path, files)
    # without its pyvenv.cfg the folder is the project's own, and both findings count
    assert [b.split(":")[0] for b in sys_path_edits(root)] == ["venv/lib/site-packages/pkg/a.py"]
    assert len(outside_references(root)) == 1
    (root / "venv" / "pyvenv.cfg").write_text("home = /usr/bin\n")
    assert sys_path_edits(root) == []
    assert outside_references(root) == []


def test_references_outside_the_repository_are_found(tmp_path):
    outside = "../" + WORKSPACE
    root = _tree(tmp_path, {
        "dpm/chute.py": f'import pathlib\nP = pathlib.Path(__file__).parents[2] / "{WORKSPACE}"\n',
        "benchmarks/b.py": f'"""runs {outside}/peers/x.sh"""\n',
        "docs/c.md": "see " + "DESIGN" + ".md section 2\n",
        ".ci/run": f"bash {outside}/hooks/x\n",
        ".hidden/d.md": "DESIGN" + ".md\n",                       # hidden folders are skipped
    })
    assert [b.split(":")[0] for b in outside_references(root)] == [
        ".ci/run", "benchmarks/b.py", "docs/c.md", "dpm/chute.py"]


def main() -> int:
    graph = import_graph()
    print("import graph (package -> packages of ours it imports; '!' = not allowed):")
    for pkg, deps in graph.items():
        arrows = ", ".join(f"{d}{'' if d in ALLOWED[pkg] else ' !'} ({len(w)})"
                           for d, w in sorted(deps.items()))
        print(f"  {pkg:8s} -> {arrows or 'nothing'}")
    findings = layer_violations() + sys_path_edits() + outside_references()
    for line in findings:
        print(line)
    print(f"{len(findings)} finding(s)")
    return 1 if findings else 0


if __name__ == "__main__":
    sys.exit(main())
