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
