"""The report's headline on a small synthetic reference folder (the thesis-steady layout:
fields.nc in the Fields schema with a time axis of windows, metrics.json)."""
import json
from pathlib import Path

import numpy as np

from granjet.fields import write_netcdf
from studies import headline

from ..compare.synthetic import region_fields


def _reference(tmp_path, n_windows=4):
    ref = tmp_path / "thesis-steady"
    ref.mkdir()
    f, s = region_fields("ellipse", dx=1e-3, model="dpm")
    rng = np.random.default_rng(5)
    wins = []
    for _ in range(n_windows):  # independent windows: 2 % depth noise each
        w = f.copy(deep=True)
        w["h"].values = f["h"].values * (1 + rng.normal(0, 0.02, f["h"].shape))
        wins.append(w)
    ds = __import__("xarray").concat(wins, dim="time").assign_coords(time=np.arange(n_windows))
    write_netcdf(ds, ref / "fields.nc")
    (ref / "metrics.json").write_text(json.dumps({"inflow_particles_per_s": 90_000.0,
                                                  "phi": 0.52}))
    return ref, s


def test_headline_reads_the_reference_with_error_bars(tmp_path):
    ref, s = _reference(tmp_path)
    rec = headline.load_reference(ref)
    assert rec["metrics"]["found"] and rec["extra"]["phi"] == 0.52
    assert rec["errors"]["max_width_m"]["n"] == 4
    assert rec["errors"]["max_width_m"]["half_width"] > 0
    # a shallow-flow record far off in length (beyond both error bars) and one within them
    far = {"series": "swe_thesis", "metrics": dict(rec["metrics"]),
           "errors": {"length_m": {"half_width": 1e-4}, "h_mean_inside_m": {"half_width": 1.0}}}
    far["metrics"]["length_m"] = rec["metrics"]["length_m"] + 0.02
    html = headline.table(rec, far)
    rows = {r.split("</td>")[0].removeprefix("<td>"): r for r in html.split("<tr>")[2:]}
    assert "<b>significant</b>" in rows["length, stagnation to lowest point (5.7.1) [mm]"]
    assert "within the error bars" in rows["mean depth inside [mm]"]
    assert "95500" in rows["inflow [particles/s]"] and "90000" in rows["inflow [particles/s]"]
    text = headline.section([far], ref)
    assert "does not exist yet" not in text and "&plusmn;" in text


def test_headline_says_when_the_reference_is_missing(tmp_path):
    text = headline.section([], tmp_path / "nothing")
    assert "does not exist yet" in text and "swe_thesis" in text
    assert "200" in text  # the thesis column is there regardless (jump strength 200 mm/m)


def test_headline_marks_an_interim_reference(tmp_path):
    ref, _ = _reference(tmp_path, n_windows=2)
    m = json.loads((ref / "metrics.json").read_text())
    (ref / "metrics.json").write_text(json.dumps(dict(m, averaged_s=[0.86, 1.06])))
    (ref / "run.json").write_text(json.dumps({"complete": False, "simulated_s": 1.06}))
    text = headline.section([], ref)
    assert "Interim DPM reference" in text and "t = 1.06 s" in text and "0.86-1.06" in text
    (ref / "run.json").write_text(json.dumps({"complete": True, "simulated_s": 3.0}))
    assert "Interim" not in headline.section([], ref)


def test_headline_takes_the_error_bars_from_metrics_json_without_window_fields(tmp_path):
    # reference/thesis-steady keeps the time-averaged field only; the windows' spread that
    # compare's CLI measured is in metrics.json and must reach the table
    ref, _ = _reference(tmp_path, n_windows=2)
    ds = __import__("xarray").open_dataset(ref / "fields.nc").load()
    write_netcdf(ds.mean("time", keep_attrs=True), ref / "fields.nc")
    m = json.loads((ref / "metrics.json").read_text())
    sp = {"length_m": {"mean": 0.03, "half_width": 0.002, "n": 4}}
    (ref / "metrics.json").write_text(json.dumps(dict(m, spread=sp)))
    rec = headline.load_reference(ref)
    assert rec["errors"] == sp
    assert "&plusmn; 2.0" in headline.table(rec, None)


def _config(ref, zeta, fall, outlet=0.015):
    (ref / "config.toml").write_text(f"[species]\ndiameter = 0.0006\n[domain]\ninclination_deg = "
                                     f"{zeta}\n[funnel]\nfall_height = {fall}\n"
                                     f"outlet_diameter = {outlet}\n")


def test_every_thesis_scale_reference_meets_its_own_matched_shallow_flow(tmp_path, monkeypatch):
    steady, _ = _reference(tmp_path)
    _config(steady, 26.7, 0.05)
    other = tmp_path / "thesis-29deg"
    other.mkdir()
    for name in ("fields.nc", "metrics.json"):
        (other / name).write_bytes((steady / name).read_bytes())
    _config(other, 29.0, 0.05)
    kin = tmp_path / "thesis-kinetic"
    kin.mkdir()
    for name in ("fields.nc", "metrics.json"):
        (kin / name).write_bytes((steady / name).read_bytes())
    _config(kin, 25.4, 0.43, outlet=0.017)
    (tmp_path / "thesis-none").mkdir()          # no fields.nc: not a reference
    refs = headline.thesis_references(tmp_path)
    assert [r["name"] for r in refs] == ["thesis-steady", "thesis-29deg", "thesis-kinetic"]
    assert (refs[1]["inclination_deg"], refs[1]["fall_height_m"]) == (29.0, 0.05)
    assert [r["nozzle_diameter_m"] for r in refs] == [0.015, 0.015, 0.017]
    base = headline.load_reference(steady)
    assert base["regime"] in ("blunted", "teardrop")
    # two matched records; each reference must find its own, not the first of the series
    recs = [{"series": "swe_thesis", "regime": "none", "matched_to": {"run_dir": str(d)},
             "metrics": dict(base["metrics"], length_m=L)}
            for d, L in ((other, 0.123), (steady, 0.0456))]
    assert headline.matched_swe(recs, steady)["metrics"]["length_m"] == 0.0456
    assert headline.matched_swe(recs, other)["metrics"]["length_m"] == 0.123
    assert headline.matched_swe(recs, tmp_path / "thesis-23deg") is None
    table = headline.study_table(recs, headline.load_study(refs))
    rows = table.split("<tr>")[2:]
    assert "thesis-steady" in rows[0] and "45.6" in rows[0] and "123.0" not in rows[0]
    assert "thesis-29deg" in rows[1] and "123.0" in rows[1]
    # the thesis's own numbers for 29 deg: length 50 mm, width 45 mm, min depth 0.68 mm
    assert "/ 50.0" in rows[1] and "/ 45.0" in rows[1] and "/ 0.68" in rows[1]
    # the highly kinetic case's (§5.9): stagnation x = -95 mm, length 120 mm, 0.17 mm deep
    assert "thesis-kinetic" in rows[2] and "teardrop" in rows[2]
    assert "/ -95.0" in rows[2] and "/ 120.0" in rows[2] and "/ 0.17" in rows[2]
    text = headline.section(recs, steady)
    assert "parameter study at the thesis's scale" in text and "thesis-29deg" in text
    pts = headline.study_records(headline.load_study(refs))
    assert {r["series"] for r in pts} == {"dpm_thesis"}
    assert [(r["inclination_deg"], r["regime"]) for r in pts] == [(26.7, base["regime"]),
                                                                 (29.0, base["regime"]),
                                                                 (25.4, base["regime"])]
    # the default sweep's shallow flow matched to each runs that folder's own nozzle
    from studies import phase_diagram as pd
    monkeypatch.setattr(pd, "thesis_references", lambda: refs)
    matched = {Path(c.matched_to).name: c.nozzle_diameter_m
               for c in pd.make_study("default").cases
               if getattr(c, "series", None) == "swe_thesis"}
    assert matched == {"thesis-steady": 0.015, "thesis-29deg": 0.015, "thesis-kinetic": 0.017}


def test_the_phase_diagram_names_each_dpm_panels_scale():
    from studies.report import _panel_title
    quick = [{"particle_diameter_m": 1.2e-3}]
    assert "d = 1.2 mm (not the thesis's scale)" in _panel_title("dpm", quick)
    assert "d = 0.6 mm (thesis scale)" in _panel_title("dpm_thesis",
                                                       [{"particle_diameter_m": 6e-4}])
    assert _panel_title("swe", quick) == "shallow flow (long plate)"
