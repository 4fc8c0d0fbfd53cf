"""Particles -> Fields -> metrics end to end, the Fields schema, the CLI and the shallow-flow model.

The synthetic 'DPM' output is a particle layer sampled from an analytic region (see
synthetic.region_fields): the coarse-grained Fields must recover its region. Tolerance on
positions: the kernel's reach (cutoff c = 3 w): a node farther than c from the analytic Fr = 1
line only sees particles from one side of it.
"""
import json
import math

import numpy as np
import pytest
import xarray as xr

from compare.coarse_grain import (
    CGGrid,
    CGParams,
    coarse_grain,
    coarse_grain_snapshots,
    depth_fields,
    section_flux,
    steady_state_error,
)
from compare.metrics import shock_metrics
from granjet.fields import (
    make_fields,
    read_fields,
    single_precision,
    validate_fields,
    write_netcdf,
)

from .synthetic import ZETA, G, particle_layer, region_fields

D, PHI, RHO_P = 5e-4, 0.55, 2500.0


def _layer(shape, seed=0, noise=0.0):
    f, s = region_fields(shape, dx=1e-3)
    rng = np.random.default_rng(seed)
    snap = particle_layer(f["h"].values, f["u"].values, f["v"].values, s["x"], s["y"], d=D,
                          phi=PHI, rho_p=RHO_P, rng=rng, noise=noise)
    return f, s, snap


@pytest.mark.parametrize("shape,cls", [("teardrop", "teardrop"), ("superellipse", "blunted")])
def test_coarse_grained_layer_recovers_region(shape, cls):
    f, s, snap = _layer(shape)
    grid = CGGrid.plate(0.0, 0.12, 0.0, 0.08, 1e-3)
    p = CGParams()  # w = 2.5 mm
    raw = coarse_grain(snap, grid, p, stress=False)
    fields = depth_fields(raw, z_extent=0.02, phi=PHI)
    assert fields.attrs["model"] == "dpm"
    m, line = shock_metrics(fields, steady_box=(0.09, 0.11, 0.0, 0.08))
    c = p.cutoff
    assert m.found and m.closed, line
    assert m.shape == cls, line
    assert abs(m.x_end_m - s["x_end"]) <= c, line
    assert abs(m.max_width_m - s["width"]) <= 2 * c, line
    assert abs(m.stagnation_x_m - s["xs"]) <= c, line
    # outside the region h -> h_out, inside far from the jump -> h0 - dip; both to within the
    # Poisson noise of the ~N particles a kernel sees (relative 1/sqrt(N), N >~ 100): 4 sigma
    assert m.h_mean_box_m == pytest.approx(s["h_out"], rel=0.4)
    assert m.h_min_m < s["h"][s["delta"] < 0].mean()


def test_time_average_steady_error_and_flux():
    # two snapshots of the same steady layer (different particle draws): the steady-state error
    # (5.12) is the sampling noise; the flux through x-sections of a uniform stream is exact
    x = np.arange(0.0005, 0.06, 1e-3)
    y = np.arange(0.0005, 0.04, 1e-3)
    h = np.full((y.size, x.size), 2e-3)
    h[np.abs(y - 0.02) > 0.01] = 0.0  # a 2 cm wide stream, its kernel tails inside the grid
    u = np.full_like(h, 0.5)
    v = np.zeros_like(h)
    snaps = []
    for seed in (1, 2):
        sn = particle_layer(h, u, v, x, y, d=D, phi=PHI, rho_p=RHO_P,
                            rng=np.random.default_rng(seed))
        sn["time"] = float(seed)
        snaps.append(sn)
    grid = CGGrid.plate(0.0, 0.06, 0.0, 0.04, 1e-3)
    run = coarse_grain_snapshots(snaps, grid, CGParams(), z_extent=0.02, phi=PHI, min_count=10,
                                 quantile_h=True)
    f = run.fields
    assert run.per_time.sizes["time"] == 2
    assert len(run.windows) == 1 and run.fields.attrs["min_count_5_13"] == 10
    inner = f.sel(x=slice(0.015, 0.045), y=slice(0.018, 0.022))  # >= c from the stream's edges
    # relative noise of h from ~ 2 pi w^2 * n_area particles per kernel
    n_area = PHI * 2e-3 / (math.pi * D ** 3 / 6)
    sig = 1 / math.sqrt(2 * math.pi * CGParams().width ** 2 * n_area)
    assert np.allclose(inner["h"].values, 2e-3, rtol=5 * sig)
    assert np.nanmax(inner["h_err"].values) < 100 * 5 * sig * 2
    assert np.allclose(inner["u"].values, 0.5, rtol=1e-12)
    # quantile depth: centres uniform in [d/2, h - d/2] is the estimator's model
    assert np.allclose(inner["h_quantile"].values, 2e-3, rtol=0.15)
    assert np.all(np.isfinite(inner["Kn"].values)) and np.all(inner["Kn"].values > 0)
    # (5.10): particles per second through x = const: n_area * width * u in the interior
    flux = section_flux(f, "x", particle_mass=f.attrs["particle_mass_kg"])
    mass = sum(float(sn["mass"].sum()) for sn in snaps) / 2
    expect = mass / f.attrs["particle_mass_kg"] / 0.06 * 0.5  # N / L * u
    # Poisson noise of N ~ 1e5 particles is < 1 %
    assert flux.sel(x=slice(0.02, 0.04)).mean().item() == pytest.approx(expect, rel=0.02)
    # a SWE-like Fields (no qx): bulk density h u
    swe = make_fields(x, y, h, u, v, model="swe", inclination_deg=ZETA)
    q = section_flux(swe, "x", bulk_density=1000.0)
    assert np.allclose(q.values, 1000.0 * 2e-3 * 0.5 * 0.02)
    with pytest.raises(ValueError, match="bulk_density"):
        section_flux(swe, "x")
    e = steady_state_error(run.per_time.isel(time=0), f)
    assert set(e.data_vars) == {"h_err", "speed_err"}


def test_fields_schema_and_netcdf_roundtrip(tmp_path):
    f, s = region_fields("ellipse")
    # Fr of make_fields is (2.178)
    fr = np.hypot(f["u"], f["v"]) / np.sqrt(G * math.cos(math.radians(ZETA)) * f["h"])
    assert np.allclose(f["Fr"].values, fr.values, rtol=1e-12)
    path = write_netcdf(f, tmp_path / "f.nc")
    g = read_fields(path)
    xr.testing.assert_allclose(f, g)
    for bad, msg in ((f.drop_vars("u"), "lacks variable 'u'"),
                     (f.assign(h=f["h"].assign_attrs(units="mm")), "units"),
                     (f.assign_attrs(model="lbm"), "model"),
                     (f.transpose("x", "y"), "dims")):
        with pytest.raises(ValueError, match=msg):
            validate_fields(bad)
    with pytest.raises(ValueError, match="inclination_deg"):
        make_fields(s["x"], s["y"], s["h"], s["h"], s["h"], model="swe", inclination_deg=95.0)


def test_single_precision_file_reads_back_as_the_rounded_field(tmp_path):
    f, _ = region_fields("ellipse")
    full = write_netcdf(f, tmp_path / "f64.nc")
    half = write_netcdf(f, tmp_path / "f32.nc", single=True)
    g = read_fields(half)
    assert all(g[v].dtype == np.float64 for v in g.data_vars)
    r = single_precision(f)
    for v in f.data_vars:        # exactly the rounded values, attrs kept; within float32's eps
        np.testing.assert_array_equal(g[v].values, r[v].values)
        assert g[v].attrs == f[v].attrs
        np.testing.assert_allclose(g[v].values, f[v].values, rtol=2**-24, atol=0)
    assert half.stat().st_size < 0.75 * full.stat().st_size


def test_cli_on_a_synthetic_run_dir(tmp_path):
    from compare.cli import main
    _, s, snap = _layer("teardrop", seed=3)
    run = tmp_path / "run" / "snapshots"
    run.mkdir(parents=True)
    for k in range(2):
        sn = dict(snap)
        sn["time"] = 0.1 * k
        sn.update(contact_i=np.zeros(0, np.int64), contact_j=np.zeros(0, np.int64),
                  contact_point=np.zeros((0, 3)), contact_normal=np.zeros((0, 3)),
                  contact_force=np.zeros((0, 3)), omega=np.zeros_like(sn["velocity"]))
        np.savez(run / f"snap_{k:06d}.npz", **sn)
    f, _ = region_fields("teardrop", dx=1e-3)
    swe_path = write_netcdf(f, tmp_path / "swe.nc")
    out = tmp_path / "out"
    rc = main([str(tmp_path / "run"), "--swe", str(swe_path), "--out", str(out), "--phi", str(PHI),
               "--t-start", "0", "--min-count", "5"])
    assert rc == 0
    res = json.loads((out / "metrics.json").read_text())
    assert res["dpm"]["shape"] == "teardrop" and res["swe"]["shape"] == "teardrop"
    assert res["dpm_cg"]["n_snapshots"] == 2
    # two snapshots, two independent windows: each metric has a mean and a t half-width
    assert res["dpm_cg"]["n_windows"] == 2 and len(res["dpm_windows"]) == 2
    assert res["dpm_spread"]["max_width_m"]["n"] == 2
    assert (out / "top_views.png").stat().st_size > 10_000
    g = read_fields(out / "dpm_fields.nc")
    assert g.attrs["model"] == "dpm" and "h_err" in g
    assert "funnel" in g.attrs["plate_flow_rule"] and g.attrs["z_cut_m"] > 0
    # --single: the file is float32, and the metrics are what that file gives
    out1 = tmp_path / "out_single"
    assert main([str(tmp_path / "run"), "--out", str(out1), "--phi", str(PHI), "--t-start", "0",
                 "--min-count", "5", "--single"]) == 0
    res1 = json.loads((out1 / "metrics.json").read_text())
    with xr.open_dataset(out1 / "dpm_fields.nc", engine="h5netcdf") as raw:
        assert raw["h"].dtype == np.float32
    again = shock_metrics(read_fields(out1 / "dpm_fields.nc"))[0].to_dict()
    assert json.loads(json.dumps(again)) == res1["dpm"]
    # bad input fails loud with the parameter named
    assert main([str(tmp_path / "nowhere"), "--out", str(out)]) == 2
    # the window's snapshots are read as used, one held at a time, as a sequence
    from compare.cli import LazySnapshots
    lazy = LazySnapshots(sorted(run.glob("snap_*.npz")))
    assert len(lazy) == 2 and lazy[-1]["time"] == 0.1 and lazy[-1] is lazy[1]
    assert lazy[0]["time"] == 0.0 and lazy._last[0] == 0       # the other one let go
    assert [sn["time"] for sn in lazy] == [0.0, 0.1] and len(lazy[1:]) == 1
    with pytest.raises(IndexError):
        lazy[2]


def test_cli_phi_that_cannot_be_estimated_is_a_clear_error(tmp_path, capsys):
    # no contacts, so no compressive sigma_zz anywhere: (5.5) has nothing to average, and the
    # CLI must say so and name the way out, not print a traceback
    from compare.cli import main
    _, _, snap = _layer("teardrop", seed=3)
    run = tmp_path / "run" / "snapshots"
    run.mkdir(parents=True)
    sn = dict(snap, time=0.0, contact_i=np.zeros(0, np.int64), contact_j=np.zeros(0, np.int64),
              contact_point=np.zeros((0, 3)), contact_normal=np.zeros((0, 3)),
              contact_force=np.zeros((0, 3)), omega=np.zeros_like(snap["velocity"]))
    np.savez(run / "snap_000000.npz", **sn)
    rc = main([str(tmp_path / "run"), "--out", str(tmp_path / "out"), "--t-start", "0"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "phi='auto'" in err and "--phi VALUE" in err and "Traceback" not in err
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_metrics_on_shallow_flow_jet():
    from swe.jet import jet  # our own package: a broken import fails here, never skips
    # a short, coarse run (the jump needs ~1 s to close; this checks the metrics read SWE output)
    case = jet(26.7, 0.05, 0.015, x_range=(-0.02, 0.10), y_range=(0.0, 0.08), cell_size_m=3e-3,
               impact_x=0.02)
    sol = case.solve(0.15, progress=False)
    m, line = shock_metrics(sol.fields)
    assert m.found, line
    # the stagnation point lies within the impact ellipse (semi-axis R / cos zeta down-slope)
    assert (abs(m.stagnation_x_m - case.impact_x)
            <= case.jet_radius / math.cos(math.radians(26.7)) + 2e-3)
    assert abs(m.stagnation_y_m - case.impact_y) <= 3e-3
    assert m.length_m > 0 and m.max_width_m > 0
