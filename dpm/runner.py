"""The scheduled run loop of the granular jet: events, writers, progress, checkpoints, resume.

The loop advances the solver in chunks of ``run.boundary_every`` steps; after each chunk comes
one *event*: removal, outlet bookkeeping, top-up (``JetScenario.boundary_event``), then the
writers whose interval has come round, then (maybe) a checkpoint. Writers only read the state,
so the trajectory does not depend on which outputs are switched on. Every schedule is counted
in events, so a resumed run continues on exactly the same chunk boundaries as an uninterrupted
one.

Checkpoint (``DIR/checkpoint.npz``, written to a temporary name, fsync'd and renamed): the
solver's ``state_dict()``, the scenario's own state (insertion RNG, counters, outlet ids), the
loop's state (event count, diagnostics accumulators, pvd entries) and the byte sizes of the
appended text files (.data/.fstat/.ene/diagnostics.csv), which are fsync'd first. Resuming
truncates those files to the recorded sizes, so a run killed at any moment and resumed writes
the same files and ends in the same state, bitwise, as an uninterrupted run.
"""
from __future__ import annotations

import json
import math
import os
import time as _time
from dataclasses import replace
from pathlib import Path

import numba
import numpy as np

from . import config as C
from . import io as dio
from .jet import JetScenario, jet_inputs

CHECKPOINT = "checkpoint.npz"
CONFIG = "config.toml"
DIAGNOSTICS = "diagnostics.csv"
SUMMARY = "summary.json"
INPUTS = "inputs.json"
RUN_LOG = "run_log.jsonl"
"""One JSON line per start and resume: simulated time, commit, date, threads."""


def _every(interval: float, event_dt: float) -> int:
    """Events between outputs for an interval in seconds (0 = never)."""
    if interval <= 0:
        return 0
    return max(1, int(round(interval / event_dt)))


class JetRun:
    """A granular-jet run in a directory. ``JetRun.start(cfg, out)`` or ``JetRun.resume(out)``,
    then ``.run()``."""

    def __init__(self, cfg: C.JetConfig, out_dir, scenario: JetScenario, state: dict):
        self.cfg = cfg
        self.dir = Path(out_dir)
        self.scen = scenario
        self.sim = scenario.sim
        self.state = state
        dt = cfg.timestep
        self.event_steps = cfg.run.boundary_every
        self.event_dt = self.event_steps * dt
        self.total_steps = cfg.total_steps
        o = cfg.output
        self.every = {k: _every(getattr(o, f"{k}_interval"), self.event_dt)
                      for k in ("data", "fstat", "ene", "snapshot", "vtk", "diagnostics")}
        self.every["checkpoint"] = _every(cfg.checkpoint.interval, self.event_dt)
        name = o.name
        self.files = {"data": self.dir / f"{name}.data", "fstat": self.dir / f"{name}.fstat",
                      "ene": self.dir / f"{name}.ene", "diagnostics": self.dir / DIAGNOSTICS}
        self._handles: dict = {}
        self._last_ckpt_wall = _time.perf_counter()

    # ------------------------------------------------------------------ construction
    @classmethod
    def start(cls, cfg: C.JetConfig, out_dir, overwrite: bool = False) -> JetRun:
        out = Path(out_dir)
        if (out / CHECKPOINT).exists() and not overwrite:
            raise ValueError(f"out = {str(out)!r} already holds a run (checkpoint.npz); "
                             "resume it with `granjet dpm resume` or choose another directory")
        out.mkdir(parents=True, exist_ok=True)
        # a replaced run must not leave files that readers would mistake for this one's
        stale = [out / CHECKPOINT, out / SUMMARY, out / "particles.pvd", out / "top_view.png",
                 out / f"{cfg.output.name}.restart", out / RUN_LOG]
        stale += (list((out / "snapshots").glob("snap_*.npz"))
                  + list((out / "vtk").glob("particles_*.vtu")))
        for p in stale:
            if p.exists():
                p.unlink()
        with dio.atomic_open(out / CONFIG) as f:
            f.write(C.to_toml(cfg))
        with dio.atomic_open(out / INPUTS) as f:
            json.dump(jet_inputs(cfg), f, indent=1)
        scen = JetScenario.build(cfg)
        state = dict(events=0, sizes={}, pvd=[], prev_diag=None, wall=0.0, particle_steps=0,
                     free_particle_steps=0)
        run = cls(cfg, out, scen, state)
        for k, p in run.files.items():
            p.write_text(dio.mercury.ENE_HEADER if k == "ene" else "")
        run._outputs(force=True)      # the initial state
        run.checkpoint(final=True)
        run._log("start")
        return run

    @classmethod
    def resume(cls, out_dir, duration: float | None = None) -> JetRun:
        """Continue the run in `out_dir` from its last checkpoint; `duration` (s) may extend it."""
        import dpm

        out = Path(out_dir)
        if not (out / CHECKPOINT).exists():
            raise ValueError(f"run directory {str(out)!r} has no {CHECKPOINT} to resume from")
        cfg = C.load_config(out / CONFIG)
        if duration is not None:
            cfg = replace(cfg, run=replace(cfg.run, duration=float(duration)))
            C.validate(cfg)
            with dio.atomic_open(out / CONFIG) as f:
                f.write(C.to_toml(cfg))
        with np.load(out / CHECKPOINT, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        sim_d = {k[4:]: v for k, v in arrays.items() if k.startswith("sim.")}
        jet_d = {k[4:]: v for k, v in arrays.items() if k.startswith("jet.")}
        state = json.loads(str(arrays["run_state"]))
        sim = dpm.Simulation.from_state_dict(sim_d)
        # thread count is not part of the physics (the core's result does not depend on it)
        sim.threads = cfg.run.threads or None
        scen = JetScenario.from_state_dict(cfg, sim, jet_d)
        run = cls(cfg, out, scen, state)
        # temporaries of a write the killed process did not finish (see granjet.atomic)
        for d in (out, out / "snapshots", out / "vtk"):
            for p in d.glob(".*.tmp*"):
                p.unlink()
        # drop whatever the killed process appended after its last checkpoint
        for k, p in run.files.items():
            size = state["sizes"].get(k, 0)
            if not p.exists() or p.stat().st_size < size:
                raise ValueError(f"{p} is shorter than at the checkpoint ({size} bytes): "
                                 "run directory damaged")
            with open(p, "r+b") as f:
                f.truncate(size)
        run._log("resume")
        return run

    # ------------------------------------------------------------------ writers
    def _append(self, key: str, text: str) -> None:
        f = self._handles.get(key)
        if f is None:
            # kept open across calls and closed in close(): no `with` block can hold it
            f = self._handles[key] = open(self.files[key], "a")  # noqa: SIM115
        f.write(text)

    def _due(self, key: str, force: bool) -> bool:
        n = self.every[key]
        return (n > 0 and self.state["events"] % n == 0) or (force and n > 0)

    def _outputs(self, force: bool = False) -> None:
        sim, cfg = self.sim, self.cfg
        with sim.timer("output"):
            box = sim.box
            if self._due("diagnostics", force):
                self._diagnostics_row()
            if self._due("ene", force):
                self._append("ene", dio.format_ene_row(dio.energies(sim)))
            if self._due("data", force):
                self._append("data", dio.format_data_step(sim.time, box, sim.positions,
                                                          sim.velocities, sim.radii,
                                                          getattr(sim, "angles", None),
                                                          sim.angular_velocities))
            if self._due("fstat", force):
                r = sim.radii
                rows = dio.fstat_rows(sim.time, sim.contacts())
                self._append("fstat", dio.format_fstat_step(sim.time, box, r.min() if len(r) else 0,
                                                            r.max() if len(r) else 0, rows))
            if self._due("snapshot", force):
                # ceil: a forced final one is new
                idx = -(-self.state["events"] // self.every["snapshot"])
                snap = dio.snapshot_from_sim(sim, cfg.domain.inclination_deg,
                                             cfg.funnel.fall_height, cfg.funnel.outlet_diameter)
                dio.write_snapshot(dio.snapshot_path(self.dir, idx), snap)
            if self._due("vtk", force):
                idx = -(-self.state["events"] // self.every["vtk"])
                rel = f"vtk/particles_{idx:06d}.vtu"
                dio.write_vtu(self.dir / rel, sim.positions, dio.particle_vtu_fields(sim),
                              time=sim.time)
                pvd = [e for e in self.state["pvd"] if e[1] != rel] + [[float(sim.time), rel]]
                self.state["pvd"] = pvd
                dio.write_pvd(self.dir / "particles.pvd", pvd)

    def _diagnostics_row(self) -> None:
        row = self.scen.diagnostics()
        prev = self.state["prev_diag"]
        if prev is None:
            rates = dict(inflow_rate=math.nan, outflow_rate=math.nan, outlet_rate=math.nan)
        else:
            dt = row["time"] - prev["time"]
            rates = dict(inflow_rate=(row["inserted"] - prev["inserted"]) / dt,
                         outflow_rate=(row["removed"] - prev["removed"]) / dt,
                         outlet_rate=(row["outlet_passed"] - prev["outlet_passed"]) / dt)
        row = {**row, **rates}
        self.state["prev_diag"] = {k: row[k]
                                   for k in ("time", "inserted", "removed", "outlet_passed")}
        cols = getattr(self, "_diag_cols", None)
        if cols is None:
            path = self.files["diagnostics"]
            if path.stat().st_size == 0:
                cols = list(row)
                self._append("diagnostics", ",".join(cols) + "\n")
            else:
                # a resumed run keeps the file's columns (a newer version's extra columns are
                # left out, a column it no longer has is NaN): every row matches the header
                with open(path) as f:
                    cols = f.readline().strip().split(",")
            self._diag_cols = cols
        vals = (row.get(c, math.nan) for c in cols)
        self._append("diagnostics", ",".join(repr(v) if isinstance(v, float) else str(v)
                                             for v in vals) + "\n")

    def _threads_used(self) -> int:
        """The numba threads the solver runs on (its own setting, else numba's default)."""
        return int(self.sim.threads or numba.config.NUMBA_NUM_THREADS)

    def _log(self, event: str) -> None:
        """Append this start or resume to RUN_LOG: a long run may span several versions of
        the code, and its summary alone names none."""
        from granjet.provenance import commit

        entry = {"event": event, "sim_time_s": float(self.sim.time), "commit": commit(),
                 "date": _time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                 "threads": self._threads_used()}
        with open(self.dir / RUN_LOG, "a") as f:
            f.write(json.dumps(entry) + "\n")
            f.flush()
            os.fsync(f.fileno())

    # ------------------------------------------------------------------ checkpoint
    def _sync_files(self) -> None:
        for f in self._handles.values():
            f.flush()
            os.fsync(f.fileno())
        self.state["sizes"] = {k: p.stat().st_size for k, p in self.files.items()}

    def checkpoint(self, final: bool = False) -> Path:
        """checkpoint.npz (the state in use only: no spare pair capacity); the MercuryDPM
        .restart (a text dump of every particle, seconds at the thesis scale) only at the
        start and the end of a run."""
        with self.sim.timer("checkpoint"):
            self._sync_files()
            arrays = {f"sim.{k}": v for k, v in self.sim.state_dict().items()}
            arrays.update({f"jet.{k}": v for k, v in self.scen.state_dict().items()})
            arrays["run_state"] = np.array(json.dumps(self.state))
            arrays["config"] = np.array(C.to_toml(self.cfg))
            with dio.atomic_open(self.dir / CHECKPOINT, "wb") as f:
                np.savez(f, **arrays)
            if final:
                dio.write_restart(self.dir / f"{self.cfg.output.name}.restart", self.sim,
                                  name=self.cfg.output.name, time_max=self.cfg.run.duration)
        self._last_ckpt_wall = _time.perf_counter()
        return self.dir / CHECKPOINT

    # ------------------------------------------------------------------ the loop
    @property
    def done(self) -> bool:
        return self.sim.step_count >= self.total_steps

    def run(self, progress: bool = True, max_events: int | None = None) -> dict:
        """Run to run.duration (or for `max_events` events); returns the summary dict."""
        sim, scen, st = self.sim, self.scen, self.state
        bar = None
        if progress:
            from tqdm.auto import tqdm
            bar = tqdm(total=self.total_steps, initial=min(sim.step_count, self.total_steps),
                       unit="step", desc="granjet dpm", dynamic_ncols=True, smoothing=0.1)
        wall0 = _time.perf_counter()
        win_t, win_ps = wall0, 0
        n_ev = 0
        wall_ck = self.cfg.checkpoint.wall_interval
        try:
            while not self.done and (max_events is None or n_ev < max_events):
                steps = min(self.event_steps, self.total_steps - sim.step_count)
                sim.run(steps=steps)
                n_free = scen.n_free()
                st["particle_steps"] += sim.n_particles * steps
                st["free_particle_steps"] += n_free * steps
                win_ps += n_free * steps
                scen.boundary_event()
                st["events"] += 1
                n_ev += 1
                last = self.done
                self._outputs(force=last)
                if last or self._due("checkpoint", False) or (
                        wall_ck > 0 and _time.perf_counter() - self._last_ckpt_wall > wall_ck):
                    st["wall"] += _time.perf_counter() - wall0
                    wall0 = _time.perf_counter()
                    self.checkpoint(final=last)
                if bar is not None:
                    bar.update(steps)
                    now = _time.perf_counter()
                    if now - win_t > 0.5 or last:
                        bar.set_postfix_str(f"t={sim.time:.4f}s N={n_free} "
                                            f"{win_ps / max(now - win_t, 1e-9):.3g} pstep/s")
                        win_t, win_ps = now, 0
        finally:
            st["wall"] += _time.perf_counter() - wall0
            if bar is not None:
                bar.close()
            for f in self._handles.values():
                f.flush()
        summary = self.summary()
        if self.done:
            with dio.atomic_open(self.dir / SUMMARY) as f:
                json.dump(summary, f, indent=1)
        return summary

    def summary(self) -> dict:
        st, sim = self.state, self.sim
        wall = max(st["wall"], 1e-12)
        return dict(time=float(sim.time), steps=int(sim.step_count), events=st["events"],
                    wall_s=st["wall"], particles_total=int(sim.n_particles),
                    particles_free=self.scen.n_free(),
                    particles_fixed=int(self.scen.n_fixed), counters=dict(self.scen.counters),
                    threads=self._threads_used(),
                    particle_steps_per_s=st["particle_steps"] / wall,
                    free_particle_steps_per_s=st["free_particle_steps"] / wall,
                    timings=dict(sim.timings))

    def close(self) -> None:
        for f in self._handles.values():
            f.close()
        self._handles.clear()


def read_diagnostics(run_dir) -> dict:
    """diagnostics.csv of a run as {column: array}."""
    path = Path(run_dir) / DIAGNOSTICS
    lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    names = lines[0].split(",")
    a = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]]).reshape(-1, len(names))
    return {n: a[:, k] for k, n in enumerate(names)}


def run_jet(cfg: C.JetConfig, out_dir, progress: bool = True, overwrite: bool = False) -> dict:
    """Start a run in `out_dir` and run it to the end; returns the summary."""
    r = JetRun.start(cfg, out_dir, overwrite=overwrite)
    try:
        return r.run(progress=progress)
    finally:
        r.close()


def read_run_log(run_dir, until: float | None = None) -> list[dict]:
    """The entries of a run directory's RUN_LOG (empty for a run that predates it); with
    ``until`` [s], those at or before that simulated time (a reduction up to a checkpoint)."""
    p = Path(run_dir) / RUN_LOG
    if not p.is_file():
        return []
    log = [json.loads(ln) for ln in p.read_text().splitlines() if ln.strip()]
    return log if until is None else [e for e in log if e["sim_time_s"] <= until + 1e-12]


def resume_jet(out_dir, progress: bool = True, duration: float | None = None) -> dict:
    r = JetRun.resume(out_dir, duration=duration)
    try:
        return r.run(progress=progress)
    finally:
        r.close()
