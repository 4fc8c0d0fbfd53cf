"""Command line: help lists presets, config errors are one clear message, run/resume/plot;
a run killed with SIGKILL and resumed ends bitwise where an uninterrupted run ends."""
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dpm import cli
from dpm import config as C
from dpm import io as dio
from dpm.runner import RUN_LOG, read_run_log

# the solver's profiling arrays (phase timers, tick calibration) hold wall-clock seconds
WALL_CLOCK_KEYS = {"sim.a__timers", "sim.a__cal", "sim.a__refresh_s"}
DURATION = 0.1
SMOKE_FAST = ["--set", "checkpoint.interval=0.004", "--set", f"run.duration={DURATION}"]


def test_help_lists_presets(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["dpm", "run", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for name in ("thesis-steady", "thesis-kinetic", "thesis-driver", "quick", "smoke"):
        assert name in out
    assert "--set" in out and "--preset" in out and "--out" in out


def test_presets_command_and_check(capsys):
    assert cli.main(["dpm", "presets"]) == 0
    assert "thesis-kinetic" in capsys.readouterr().out
    assert cli.main(["dpm", "check", "--preset", "smoke", "--set", "funnel.fall_height=0.03"]) == 0
    text = capsys.readouterr().out
    assert "fall_height = 0.03" in text


def test_config_errors_exit_2_with_one_message_each(capsys, tmp_path):
    code = cli.main(["dpm", "run", "--preset", "smoke", "--out", str(tmp_path / "r"),
                     "--set", "funnel.nrings=3", "--set", "species.restitution=2"])
    assert code == 2
    err = capsys.readouterr().err
    assert "funnel.nrings" in err and "species.restitution = 2" in err
    assert "Traceback" not in err
    assert not (tmp_path / "r").exists()          # validated before any work
    assert cli.main(["dpm", "run", "--out", str(tmp_path / "r")]) == 2
    assert cli.main(["dpm", "resume", str(tmp_path / "nothing")]) == 2


def test_run_resume_extend_and_plot(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["dpm", "run", "--preset", "smoke", "--out", str(out), "--no-progress",
                     "--set", "run.duration=0.02"]) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["time"] == pytest.approx(0.02, abs=2e-5)
    assert cli.main(["dpm", "resume", str(out), "--duration", "0.03", "--no-progress"]) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["time"] == pytest.approx(0.03, abs=2e-5)
    assert C.load_config(out / "config.toml").run.duration == 0.03
    assert cli.main(["dpm", "plot", str(out)]) == 0
    png = Path(capsys.readouterr().out.strip())
    assert png.exists() and png.read_bytes()[:4] == b"\x89PNG"


def _granjet(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "dpm.cli", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, **kw)


def _events(ckpt: Path) -> int:
    try:
        with np.load(ckpt, allow_pickle=False) as z:
            return json.loads(str(z["run_state"]))["events"]
    except (FileNotFoundError, OSError, ValueError, KeyError):
        return -1


def _tree(run_dir: Path) -> dict:
    """Every file of a run directory except the wall-clock summary and the log of starts and
    resumes (dates; the resumed run has one more entry), as bytes."""
    return {p.relative_to(run_dir).as_posix(): p.read_bytes()
            for p in sorted(run_dir.rglob("*"))
            if p.is_file() and p.name not in ("summary.json", "checkpoint.npz", RUN_LOG)}


def test_sigkill_and_resume_is_bitwise_identical(tmp_path):
    ref, cut = tmp_path / "ref", tmp_path / "cut"
    t0 = time.time()
    p = _granjet("dpm", "run", "--preset", "smoke", "--out", str(ref), "--no-progress", *SMOKE_FAST)
    assert p.wait(timeout=300) == 0, p.stderr.read()
    t_ref = time.time() - t0       # the whole run's wall time, start-up included

    p = _granjet("dpm", "run", "--preset", "smoke", "--out", str(cut), "--no-progress", *SMOKE_FAST)
    # wait for a checkpoint after the start, then kill at a random moment between checkpoints
    deadline = time.time() + 300
    while _events(cut / "checkpoint.npz") <= 0:
        assert p.poll() is None, "run ended before it could be killed: " + p.stderr.read().decode()
        assert time.time() < deadline
        time.sleep(0.05)
    # after the first checkpoint 96 % of the simulated time is left; a tenth of the
    # run's wall time (which includes the start-up) keeps the kill well before its end on a
    # quiet machine as on a loaded one
    time.sleep(random.Random(0).uniform(0.0, 0.1 * t_ref))
    if p.poll() is not None:
        pytest.fail("run finished before the kill; make SMOKE_FAST longer")
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    if (cut / "summary.json").exists():
        pytest.fail("run wrote its summary before the kill landed; make SMOKE_FAST longer")
    assert p.returncode == -signal.SIGKILL
    killed_at = _events(cut / "checkpoint.npz")
    assert killed_at > 0

    r = _granjet("dpm", "resume", str(cut), "--no-progress")
    assert r.wait(timeout=300) == 0, r.stderr.read()

    a, b = _tree(ref), _tree(cut)
    assert sorted(a) == sorted(b)
    different = [k for k in a if a[k] != b[k]]
    assert different == [], different            # every output file, byte for byte
    assert [e["event"] for e in read_run_log(cut)] == ["start", "resume"]
    assert [e["event"] for e in read_run_log(ref)] == ["start"]
    # the final checkpoint: the solver's and the scenario's state, bitwise; only the wall-clock
    # bookkeeping (phase timers, wall seconds) may differ
    with np.load(ref / "checkpoint.npz") as za, np.load(cut / "checkpoint.npz") as zb:
        assert za.files == zb.files
        for k in za.files:
            if k in WALL_CLOCK_KEYS:
                continue
            if k == "run_state":
                sa, sb = json.loads(str(za[k])), json.loads(str(zb[k]))
                sa.pop("wall"), sb.pop("wall")
                assert sa == sb
                continue
            assert za[k].dtype == zb[k].dtype and np.array_equal(za[k], zb[k]), k
    snap = dio.read_snapshot(dio.list_snapshots(cut)[-1])
    assert snap["time"] == pytest.approx(DURATION, abs=2e-5)
