"""The only plotting module of compare/: top views of h and Fr with the Fr = 1 line (thesis
figures 5.12-5.14), one row per Fields Dataset, side by side for the two models."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from granjet.fields import validate_fields

from .metrics import _select_time


def top_views(fields_list, path, *, labels=None, metrics=None, time=None, h_max_mm=None,
              fr_max: float = 3.0, dpi: int = 120) -> Path:
    """Write a PNG with, per Fields Dataset, a row of two top views: h [mm] and Fr.

    fields_list: Fields Datasets (any model); labels: row titles (default the model attr);
    metrics: optional ShockMetrics per Dataset (marks the stagnation point, the region's
    down-slope end and the minimum depth); h_max_mm: colour limit for h (default: the largest
    99th percentile over the Datasets); fr_max: colour limit for Fr. The Fr = 1 contour is
    drawn in black on both panels. Written atomically (temporary file, then os.replace).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fl = [_select_time(validate_fields(f), time) for f in fields_list]
    if not fl:
        raise ValueError("top_views needs at least one Fields Dataset")
    labels = labels or [str(f.attrs["model"]) for f in fl]
    if h_max_mm is None:
        h_max_mm = max(float(np.nanpercentile(f["h"].values, 99)) * 1e3
                       if np.isfinite(f["h"].values).any() else 1.0 for f in fl)
    n = len(fl)
    ext0 = fl[0]
    aspect = (np.ptp(ext0.y.values) + 1e-12) / (np.ptp(ext0.x.values) + 1e-12)
    fig, axes = plt.subplots(n, 2, figsize=(11, max(2.5, 5.2 * aspect) * n + 0.6),
                             squeeze=False, constrained_layout=True)
    for r, (f, lab) in enumerate(zip(fl, labels, strict=True)):
        x, y = f["x"].values, f["y"].values
        fr = np.asarray(f["Fr"].values, float)
        for c, (var, scale, vmax, cmap, title) in enumerate(
                (("h", 1e3, h_max_mm, "viridis", "h [mm]"), ("Fr", 1.0, fr_max, "magma", "Fr"))):
            ax = axes[r, c]
            val = np.asarray(f[var].values, float) * scale
            im = ax.pcolormesh(x, y, np.ma.masked_invalid(val), vmin=0, vmax=vmax, cmap=cmap,
                               shading="nearest")
            if np.nanmax(np.where(np.isfinite(fr), fr, -1)) > 1 and np.nanmin(fr) < 1:
                ax.contour(x, y, np.ma.masked_invalid(fr), levels=[1.0], colors="k",
                           linewidths=1.0)
            if metrics is not None and metrics[r] is not None and metrics[r].found:
                m = metrics[r]
                ax.plot([m.stagnation_x_m], [m.stagnation_y_m], "w+", ms=9, mew=2)
                ax.plot([m.h_min_x_m], [m.h_min_y_m], "cx", ms=7, mew=2)
                ax.axvline(m.x_end_m, color="w", ls=":", lw=1)
            ax.set_aspect("equal")
            ax.set_title(f"{lab}: {title}")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            fig.colorbar(im, ax=ax, shrink=0.9)
    return save_png(fig, path, dpi)


def palette_png(src) -> bytes:
    """The PNG ``src`` (a path or the bytes) re-encoded with a 256-colour palette: about a
    third of the bytes of matplotlib's RGBA for these plots."""
    import io

    from PIL import Image  # matplotlib's own dependency

    buf = io.BytesIO()
    with Image.open(io.BytesIO(src) if isinstance(src, bytes) else src) as im:
        im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(
            buf, format="png", optimize=True)
    return buf.getvalue()


def save_png(fig, path, dpi=110, palette=False) -> Path:
    """Write `fig` as PNG atomically (temporary file, then os.replace) and close it;
    ``palette``: with a 256-colour palette (:func:`palette_png`), for committed figures."""
    import io

    import matplotlib.pyplot as plt

    from granjet.atomic import atomic_path
    path = Path(path)
    try:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        data = palette_png(buf.getvalue()) if palette else buf.getvalue()
        with atomic_path(path) as tmp:
            Path(tmp).write_bytes(data)
    finally:
        plt.close(fig)
    return path
