"""studies/thesis_reference.py end to end on the smoke preset: run, reduce, the folder's files."""
import json

import pytest

from granjet.fields import read_fields, validate_fields
from studies import thesis_reference as R

FILES = {"fields.nc", "metrics.json", "run.json", "diagnostics.csv", "inputs.json",
         "config.toml", "top_view.png"}


def test_smoke_reference_folder(tmp_path):
    run, out = tmp_path / "run", tmp_path / "ref"
    args = ["--preset", "smoke", "--run-dir", str(run), "--out", str(out), "--average", "0.05",
            "--phi", "0.55", "--windows", "2"]
    assert R.main(args) == 0
    assert {p.name for p in out.iterdir()} == FILES
    assert sum(p.stat().st_size for p in out.iterdir()) < R.MAX_BYTES
    validate_fields(read_fields(out / "fields.nc"))
    m = json.loads((out / "metrics.json").read_text())
    for key in ("inflow_particles_per_s", "phi", "stagnation_x_m", "h_mean_outside_box_m",
                "steady_error", "length_m", "max_width_m", "h_min_m"):
        assert key in m
    assert m["phi"] == 0.55 and m["inflow_particles_per_s"] > 0
    r = json.loads((out / "run.json").read_text())
    assert r["simulated_s"] == pytest.approx(0.16, abs=1e-4)
    assert r["peak_particles"] == r["peak_free_particles"] + r["fixed_particles"]
    assert "--preset smoke" in r["command"]
    # which code ran it: one start at t = 0, with the commit the reduction also names
    [start] = r["run_log"]
    assert start["event"] == "start" and start["sim_time_s"] == 0.0
    assert start["commit"].split("-")[0] == r["commit"].split("-")[0] and start["threads"] >= 1
    # the run is kept: a second call only reduces again, replacing the folder as a whole
    (out / "stale.txt").write_text("x")
    assert R.main(args + ["--reduce-only"]) == 0
    assert {p.name for p in out.iterdir()} == FILES
    assert r["complete"] is True

    # a run in progress: no summary yet, and the live process has written past its checkpoint
    (run / "summary.json").unlink()
    diag = run / "diagnostics.csv"
    last = diag.read_text().splitlines()[-1].split(",")
    diag.write_text(diag.read_text() + ",".join([repr(float(last[0]) + 0.5)] + last[1:]) + "\n")
    before = {p.name: p.stat().st_size for p in run.iterdir() if p.is_file()}
    assert R.main(args + ["--reduce-only"]) == 2            # not finished: refused ...
    assert R.main(args + ["--interim"]) == 0                # ... unless asked for as interim
    r = json.loads((out / "run.json").read_text())
    assert r["complete"] is False and r["simulated_s"] == pytest.approx(0.16, abs=1e-4)
    assert r["threads"] == start["threads"]      # from the run log: no summary to say it
    rows = (out / "diagnostics.csv").read_text().splitlines()[1:]
    times = [float(ln.split(",")[0]) for ln in rows]
    assert max(times) <= r["simulated_s"] + 1e-12            # nothing past the checkpoint
    # the live run is not touched (resuming would have truncated its files)
    assert {p.name: p.stat().st_size for p in run.iterdir() if p.is_file()} == before
    # a resume is logged at its checkpoint's time
    from dpm.runner import JetRun, read_run_log
    JetRun.resume(run).close()
    log = read_run_log(run)
    assert [e["event"] for e in log] == ["start", "resume"]
    assert log[1]["sim_time_s"] == pytest.approx(0.16, abs=1e-4)


def test_reduce_only_without_a_finished_run_is_a_clear_error(tmp_path, capsys):
    assert R.main(["--run-dir", str(tmp_path / "none"), "--out", str(tmp_path / "o"),
                   "--reduce-only"]) == 2
    assert "run-dir" in capsys.readouterr().err


def test_phi_box_is_the_thesis_box_of_the_case():
    """phi (5.5) where the thesis measured it: its main box (granjet compare's default) except
    at H_f = 75 mm, x > 0.14 m (§5.8.2); --phi-box overrides."""
    p = R.build_parser()
    assert R.with_defaults(p.parse_args([])).phi_box is None
    assert R.with_defaults(p.parse_args(["--preset", "thesis-29deg"])).phi_box is None
    assert R.with_defaults(p.parse_args(["--preset", "thesis-hf75"])).phi_box == (
        0.14, 0.25, 0.05, 0.10)
    a = R.with_defaults(p.parse_args(["--preset", "thesis-hf75", "--phi-box", "0.1", "0.2",
                                      "0.0", "0.1"]))
    assert a.phi_box == (0.1, 0.2, 0.0, 0.1)
    # the hf75 box lies on that preset's plate
    R.check_plate_box(R.PHI_BOXES["thesis-hf75"], R.run_config("thesis-hf75", []), "phi-box")


def test_the_kinetic_case_is_reduced_with_the_thesis_phi_on_a_coarser_grid(tmp_path, capsys):
    p = R.build_parser()
    a = R.with_defaults(p.parse_args(["--preset", "thesis-kinetic"]))
    assert (a.phi, a.dx, a.phi_box, a.extent, a.average) == ("0.516", 0.002, None, None, 0.1)
    a = R.with_defaults(p.parse_args(["--preset", "thesis-kinetic", "--phi", "auto", "--dx",
                                      "0.002", "--extent", "-0.3", "0.2", "0.0", "0.25",
                                      "--average", "0.5"]))
    assert (a.phi, a.dx, a.extent, a.average) == ("auto", 0.002, (-0.3, 0.2, 0.0, 0.25), 0.5)
    a = R.with_defaults(p.parse_args([]))
    assert (a.phi, a.dx, a.extent, a.average) == ("auto", 0.001, None, 0.5)
    with pytest.raises(SystemExit):
        R.main(["--preset", "smoke", "--run-dir", str(tmp_path / "r"), "--dx", "0"])
    assert "--dx = 0.0 is not allowed" in capsys.readouterr().err
    # an extent off the plate is refused before the run
    assert R.main(["--preset", "smoke", "--run-dir", str(tmp_path / "r"), "--extent", "0.0",
                   "0.5", "0.0", "0.04"]) == 2
    assert "extent" in capsys.readouterr().err and not (tmp_path / "r").exists()


@pytest.mark.parametrize("box", [["0.05", "0.02", "0.0", "0.04"],     # X0 > X1
                                 ["0.0", "0.09", "0.0", "0.04"],      # past the plate's end
                                 ["0.0", "0.05", "-0.01", "0.04"]])   # off its side
def test_a_phi_box_off_the_plate_is_refused_before_the_run(tmp_path, capsys, box):
    run = tmp_path / "run"
    assert R.main(["--preset", "smoke", "--run-dir", str(run), "--out", str(tmp_path / "o"),
                   "--phi-box", *box]) == 2
    err = capsys.readouterr().err
    assert "phi-box" in err and "plate" in err
    assert not run.exists()


def test_the_reduction_is_given_the_phi_box(tmp_path, capsys):
    run, out = tmp_path / "run", tmp_path / "ref"
    base = ["--preset", "smoke", "--run-dir", str(run), "--out", str(out), "--average", "0.05",
            "--windows", "2", "--phi", "0.55"]
    assert R.main(base) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["coarse_graining"]["phi_box_m"] != [0.03, 0.06, 0.01, 0.03]
    # (the smoke flow is too thin for phi 'auto'; the box is recorded with the given phi)
    assert R.main(base + ["--reduce-only", "--phi-box", "0.03", "0.06", "0.01", "0.03",
                          "--dx", "0.002", "--extent", "0.0", "0.08", "0.0", "0.04"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["coarse_graining"]["phi_box_m"] == [0.03, 0.06, 0.01, 0.03]
    assert m["coarse_graining"]["dx_m"] == 0.002
    f = read_fields(out / "fields.nc")
    assert f.sizes["x"] == 40 and f.sizes["y"] == 20          # the extent on a 2 mm grid
    # phi 'auto' on that thin flow: the coarse-graining's own error, a status, no traceback,
    # the folder as it was and no work folder left
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    assert R.main(base[:-2] + ["--reduce-only"]) == 2
    err = capsys.readouterr().err
    assert "phi" in err and "--phi VALUE" in err and "Traceback" not in err
    assert "unchanged" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not out.with_name(out.name + ".tmp").exists()


def test_the_evolution_of_an_unsteady_run(tmp_path, capsys):
    """--evolution measures the --average window ending at each time beside the run's end: the
    end's entry is the folder's own metrics, each entry its own window's."""
    run, out = tmp_path / "run", tmp_path / "ref"
    base = ["--preset", "smoke", "--run-dir", str(run), "--out", str(out), "--average", "0.05",
            "--windows", "2", "--phi", "0.55"]
    # outside (average, duration): refused before the run starts
    for t in ("0.05", "0.16", "nan"):
        assert R.main(base + ["--evolution", "0.1", t]) == 2
        assert "evolution" in capsys.readouterr().err and not run.exists()
    assert R.main(base + ["--evolution", "0.08", "0.12"]) == 0
    assert {p.name for p in out.iterdir()} == FILES | {"evolution.json", "evolution.png"}
    assert sum(p.stat().st_size for p in out.iterdir()) < R.MAX_BYTES
    evo = json.loads((out / "evolution.json").read_text())
    m = json.loads((out / "metrics.json").read_text())
    times = evo["times"]
    # (the run ends on its last step, 1.4e-6 s past 0.16 s)
    assert [e["t_end_s"] for e in times] == pytest.approx([0.08, 0.12, 0.16], abs=1e-5)
    assert [e["averaged_s"][0] for e in times] == pytest.approx([0.03, 0.07, 0.11], abs=1e-5)
    assert times[-1]["metrics"]["h_mean_inside_m"] == m["h_mean_inside_m"]
    assert times[-1]["metrics"]["length_m"] == m["length_m"]
    assert times[-1]["spread"] == m["spread"]
    # the flow is still spreading at t = 0.08 s: the windows differ
    assert times[0]["metrics"]["area_m2"] != times[-1]["metrics"]["area_m2"]
    # the defaults: the kinetic case's every 0.5 s, none for the steady cases; an interim
    # reduction skips the times past its end
    p = R.build_parser()
    assert R.with_defaults(p.parse_args(["--preset", "thesis-kinetic"])).evolution == (
        0.5, 1.0, 1.5, 2.0, 2.5)
    assert R.with_defaults(p.parse_args([])).evolution == ()
    assert R.with_defaults(p.parse_args(["--preset", "thesis-kinetic", "--evolution"])
                           ).evolution == ()
    (run / "summary.json").unlink()
    # (the run as if it were to go on to 0.3 s: 0.2 s lies past its checkpoint at 0.16 s)
    assert R.main(base + ["--interim", "--set", "run.duration=0.3", "--evolution", "0.08",
                          "0.2"]) == 0
    assert [e["t_end_s"] for e in json.loads((out / "evolution.json").read_text())["times"]
            ] == pytest.approx([0.08, 0.16], abs=1e-5)
