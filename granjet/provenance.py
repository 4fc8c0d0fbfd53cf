"""What code produced a result: the git commit of the source tree, and whether it had
uncommitted changes to tracked files."""
from __future__ import annotations

import subprocess
from pathlib import Path

_TREE = Path(__file__).resolve().parent


def commit() -> str:
    """HEAD of the repository holding this package, with ``-dirty`` when a tracked file
    differs from it; ``"unknown"`` outside a git checkout (an installed wheel)."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"],
                              capture_output=True, text=True, cwd=_TREE, check=True
                              ).stdout.strip()
        dirty = subprocess.run(["git", "diff", "--quiet", "HEAD", "--"], cwd=_TREE,
                               capture_output=True).returncode == 1
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("-dirty" if dirty else "")
