"""A case's files under ``ROOT/cases/<case_id>/`` and whether it is finished.

Each case writes ``fields.nc`` (the Fields Dataset) and then ``metrics.json`` (the config, the
metrics with their error bars, the regime and timings), each to a temporary name and
``os.replace``'d, ``metrics.json`` last. A case is *finished* when ``metrics.json`` parses,
carries this :data:`SCHEMA` and the same config and ``fields.nc`` opens
(:func:`case_status`); anything else is *broken* and is redone from scratch (a DPM case
resumes from its own checkpoint if its ``run/config.toml`` is the same configuration).
A shallow-flow case matched to a DPM folder (``SweCase.matched_to``, a run or reference folder)
also records that folder's :func:`source_fingerprint`: regenerating the folder makes the case
*broken*, so a rerun matches the jet as the folder now has it; one whose record does not say
it was measured through the particles' kernel (``measured_through_kernel``) is broken too.
A failed case leaves ``error.json`` beside them.
"""
from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np

from granjet.atomic import atomic_open

from .cases import case_config, case_id, partner_id

#: 3: DPM cases reduced by compare.coarse_grain.reduce_plate_flow (falling-column rule,
#: basal velocity), so an older DPM case is re-reduced from its kept run
SCHEMA = 3
"""Version of metrics.json (2: flow-based metrics with error bars); another version is broken."""


MATCH_FILES = ("inputs.json", "config.toml", "diagnostics.csv", "metrics.json")
"""What ``swe.jet.read_dpm_inputs`` reads from a DPM folder to match a jet to it."""


def source_fingerprint(folder) -> str:
    """SHA-1 of the :data:`MATCH_FILES` ``folder`` holds (name and bytes of each): what a
    matched shallow-flow case was matched to."""
    h = hashlib.sha1()
    for name in MATCH_FILES:
        p = Path(folder) / name
        if p.is_file():
            h.update(name.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def case_dir(root, case) -> Path:
    return Path(root) / "cases" / case_id(case)


def _json_default(o):
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def write_json(obj, path) -> Path:
    """Atomic JSON write (numpy scalars and arrays as plain numbers and lists)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path) as fh:
        json.dump(obj, fh, indent=1, default=_json_default)
    return path


def read_metrics(path) -> dict | None:
    """A JSON file's content, or None when it is missing or does not parse."""
    try:
        with open(path) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def case_status(root, case) -> str:
    """``"done"`` (finished, same config, the same matched folder, fields.nc opens),
    ``"missing"`` or ``"broken"``."""
    d = case_dir(root, case)
    if not d.exists():
        return "missing"
    rec = read_metrics(d / "metrics.json")
    if (rec is None or rec.get("schema") != SCHEMA or rec.get("status") != "done"
            or rec.get("config") != case_config(case)):
        return "broken"
    # matched to a DPM jet: measured through the particles' kernel (an older record is not)
    if getattr(case, "matched_to", None) and "measured_through_kernel" not in rec:
        return "broken"
    # matched to a folder: done only for the jet as the folder has it now
    if (getattr(case, "matched_to", None) and partner_id(case) is None
            and (rec.get("matched_to") or {}).get("fingerprint")
            != source_fingerprint(case.matched_to)):
        return "broken"
    try:
        import xarray as xr
        with xr.open_dataset(d / "fields.nc", engine="h5netcdf") as ds:
            if "h" not in ds:
                return "broken"
    except (OSError, ValueError, KeyError):  # a missing, truncated or foreign file; a broken
        return "broken"                      # h5netcdf or xarray raises, loudly
    return "done"


def clear(d: Path, keep=()) -> None:
    """Remove a broken case's outputs, keeping the names in ``keep``."""
    if not d.exists():
        return
    for p in d.iterdir():
        if p.name in keep:
            continue
        if p.is_dir():
            shutil.rmtree(p)
        else:
            p.unlink()
