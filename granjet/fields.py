"""The Fields schema (docs/design.md section 1): the contract between the two models.

A Fields Dataset has dims ``(y, x)`` or ``(time, y, x)``, coords ``x``, ``y`` (cell centres, m,
uniformly spaced, increasing) and at least the variables

======  ===============================================  =====
``h``   flow depth normal to the plate                   m
``u``   depth-averaged down-slope velocity               m/s
``v``   depth-averaged cross-slope velocity              m/s
``Fr``  Froude number ``|u| / sqrt(g h cos zeta)`` (2.178)  1
======  ===============================================  =====

(``nu``, the depth-averaged volume fraction, is added by the DPM side). Attrs: ``model``
(``"dpm"`` or ``"swe"``), ``inclination_deg``, ``fall_height_m``, ``nozzle_diameter_m``.
Every variable carries a ``units`` attr.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import xarray as xr

from .errors import ConfigError, check_range

REQUIRED_VARS = {"h": "m", "u": "m/s", "v": "m/s", "Fr": "1"}
"""Variables every Fields Dataset has, with their units."""
REQUIRED_ATTRS = ("model", "inclination_deg", "fall_height_m", "nozzle_diameter_m")
MODELS = ("dpm", "swe")
G_STANDARD = 9.81
"""Default gravitational acceleration [m/s^2] where a Dataset does not say (attr ``g``)."""


def froude(h, u, v, g: float, inclination_deg: float, h_min: float = 0.0):
    """Froude number ``sqrt(u^2 + v^2) / sqrt(g h cos zeta)`` (2.178, dimensional) [1].

    NaN where ``h <= h_min`` or ``h`` is not finite (no flow, no Froude number).
    """
    h = np.asarray(h, float)
    speed = np.hypot(np.asarray(u, float), np.asarray(v, float))
    gc = g * math.cos(math.radians(inclination_deg))
    wet = np.isfinite(h) & (h > h_min)
    with np.errstate(invalid="ignore", divide="ignore"):
        fr = speed / np.sqrt(gc * np.where(wet, h, np.nan))
    return np.where(wet, fr, np.nan)


def make_fields(x, y, h, u, v, *, model: str, inclination_deg: float,
                fall_height_m: float = float("nan"), nozzle_diameter_m: float = float("nan"),
                g: float = G_STANDARD, time=None, Fr=None, nu=None, extra: dict | None = None,
                attrs: dict | None = None, h_min: float = 0.0) -> xr.Dataset:
    """Build a validated Fields Dataset.

    x, y: cell-centre coordinates [m], 1-D, uniform, increasing.
    h, u, v: flow depth [m] and depth-averaged velocities [m/s], shape ``(ny, nx)`` or
        ``(nt, ny, nx)`` when ``time`` [s] is given.
    model: ``"dpm"`` or ``"swe"``.
    inclination_deg: plate inclination zeta [deg], in [0, 90).
    fall_height_m, nozzle_diameter_m: jet scenario attributes [m] (NaN if not a jet).
    g: gravitational acceleration [m/s^2], > 0.
    Fr: Froude number [1]; computed from h, u, v (2.178) when omitted.
    nu: depth-averaged volume fraction [1] (DPM).
    extra: more variables, ``name -> (array, units)`` or ``name -> DataArray`` with a units attr.
    attrs: more Dataset attributes (what produced it).
    h_min: depth [m] at or below which Fr is NaN when computed here.
    """
    if model not in MODELS:
        raise ConfigError(f"model = {model!r} is not allowed: must be one of {MODELS}")
    check_range("inclination_deg", inclination_deg, 0.0, 90.0, hi_open=True, units="deg")
    check_range("g", g, 0.0, None, lo_open=True, units="m/s^2")
    dims = ("y", "x") if time is None else ("time", "y", "x")
    h = np.asarray(h, float)
    if Fr is None:
        Fr = froude(h, u, v, g, inclination_deg, h_min)
    data = {
        "h": (dims, h, {"units": "m", "long_name": "flow depth normal to the plate"}),
        "u": (dims, np.asarray(u, float), {"units": "m/s",
                                           "long_name": "depth-averaged down-slope velocity"}),
        "v": (dims, np.asarray(v, float), {"units": "m/s",
                                           "long_name": "depth-averaged cross-slope velocity"}),
        "Fr": (dims, np.asarray(Fr, float), {"units": "1",
                                             "long_name": "Froude number |u|/sqrt(g h cos zeta)"}),
    }
    if nu is not None:
        data["nu"] = (dims, np.asarray(nu, float),
                      {"units": "1", "long_name": "depth-averaged volume fraction"})
    coords = {"y": ("y", np.asarray(y, float),
                    {"units": "m", "long_name": "cross-slope cell centre"}),
              "x": ("x", np.asarray(x, float),
                    {"units": "m", "long_name": "down-slope cell centre"})}
    if time is not None:
        coords["time"] = ("time", np.atleast_1d(np.asarray(time, float)), {"units": "s"})
    a = {"model": model, "inclination_deg": float(inclination_deg),
         "fall_height_m": float(fall_height_m), "nozzle_diameter_m": float(nozzle_diameter_m),
         "g": float(g)}
    if attrs:
        a.update(attrs)
    ds = xr.Dataset(data, coords=coords, attrs=a)
    for name, val in (extra or {}).items():
        if isinstance(val, xr.DataArray):
            ds[name] = val
        else:
            arr, units = val
            ds[name] = (dims, np.asarray(arr, float), {"units": units})
    return validate_fields(ds)


def _uniform(c: np.ndarray, name: str) -> None:
    if c.ndim != 1 or c.size < 1:
        raise ValueError(f"coord {name} has shape {c.shape}; need a 1-D axis of cell centres")
    if c.size == 1:  # a single cell across (a 1-D strip): trivially uniform
        return
    d = np.diff(c)
    if not np.all(d > 0):
        raise ValueError(f"coord {name} must be strictly increasing")
    if np.max(np.abs(d - d.mean())) > 1e-6 * abs(d.mean()):
        raise ValueError(f"coord {name} must be uniformly spaced (spacing varies from "
                         f"{d.min()!r} to {d.max()!r} m)")


def validate_fields(ds: xr.Dataset) -> xr.Dataset:
    """Check ``ds`` against the Fields schema; return it unchanged or raise ValueError naming
    the problem."""
    if not isinstance(ds, xr.Dataset):
        raise ValueError(f"fields must be an xarray.Dataset, got {type(ds).__name__}")
    for name, units in REQUIRED_VARS.items():
        if name not in ds:
            raise ValueError(f"Fields lacks variable {name!r} (required: {sorted(REQUIRED_VARS)})")
        if ds[name].attrs.get("units") != units:
            raise ValueError(f"Fields variable {name!r} has units {ds[name].attrs.get('units')!r}; "
                             f"must be {units!r}")
    dims = ds["h"].dims
    if dims not in (("y", "x"), ("time", "y", "x")):
        raise ValueError(f"Fields dims are {dims}; must be ('y', 'x') or ('time', 'y', 'x')")
    for name in ds.data_vars:
        if "units" not in ds[name].attrs:
            raise ValueError(f"Fields variable {name!r} has no 'units' attr")
    for name in REQUIRED_VARS:
        if ds[name].dims != dims:
            raise ValueError(f"Fields variable {name!r} has dims {ds[name].dims}; expected {dims}")
    for c in ("x", "y"):
        if c not in ds.coords:
            raise ValueError(f"Fields lacks coord {c!r}")
        _uniform(np.asarray(ds[c].values, float), c)
    for a in REQUIRED_ATTRS:
        if a not in ds.attrs:
            raise ValueError(f"Fields lacks attr {a!r} (required: {REQUIRED_ATTRS})")
    if ds.attrs["model"] not in MODELS:
        raise ValueError(f"Fields attr model = {ds.attrs['model']!r} must be one of {MODELS}")
    inc = float(ds.attrs["inclination_deg"])
    if not (0.0 <= inc < 90.0):
        raise ValueError(f"Fields attr inclination_deg = {inc!r} must lie in [0, 90)")
    return ds


def single_precision(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` with its float64 data variables rounded to float32 and held as float64 again:
    the values a single-precision file (``write_netcdf(..., single=True)``) gives back, so
    that what is measured on them is what a reader of the file measures."""
    out = ds.copy(deep=False)
    for v in out.data_vars:
        if out[v].dtype == np.float64:
            out[v] = out[v].astype(np.float32).astype(np.float64)
    return out


def write_netcdf(ds: xr.Dataset, path, single: bool = False) -> Path:
    """Write ``ds`` to ``path`` (h5netcdf engine) atomically: a temporary file beside it, then
    os.replace. Variables are stored losslessly compressed (gzip level 4 with byte shuffle,
    which every netCDF-4/HDF5 reader decodes): a 1 mm field of the thesis's plate shrinks from
    5.6 to 3.5 MB. ``single``: float64 variables are stored as float32 (7 significant digits,
    far finer than a coarse-grained field's statistical noise; about half the bytes);
    :func:`open_fields` reads them back as float64, equal to :func:`single_precision` of
    ``ds``."""
    from .atomic import atomic_path
    path = Path(path)
    out = ds.copy(deep=False)
    # NetCDF attributes cannot hold bools or None
    out.attrs = {k: (int(v) if isinstance(v, bool) else v) for k, v in ds.attrs.items()
                 if v is not None}
    enc = {v: {"compression": "gzip", "compression_opts": 4, "shuffle": True}
           for v in out.data_vars if out[v].dtype.kind in "fiu" and out[v].ndim > 0}
    if single:
        for v in enc:
            if out[v].dtype == np.float64:
                enc[v]["dtype"] = "float32"
    with atomic_path(path) as tmp:
        out.to_netcdf(tmp, engine="h5netcdf", encoding=enc)
    return path


def open_fields(path) -> xr.Dataset:
    """A Fields NetCDF file loaded into memory, float32 variables as float64 (a file written
    with ``single=True`` reads back as the float64 values it was measured on); not
    validated (:func:`read_fields` validates)."""
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        ds = ds.load()
    for v in ds.data_vars:
        if ds[v].dtype == np.float32:
            ds[v] = ds[v].astype(np.float64)
    return ds


def read_fields(path) -> xr.Dataset:
    """Open a Fields NetCDF file (loaded into memory) and validate it."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"fields path = {str(path)!r} is not a file")
    return validate_fields(open_fields(p))
