"""Paired cases with matched inputs (issue 12): a DPM case's shallow-flow partner takes the jet
of that DPM case's own run (``swe.jet.from_dpm`` of its run directory: measured outlet flux,
falling-column speed and radius, impact point) and the phi of its coarse-graining, runs after
it in the sweep, and says in its record what it was matched to."""
import json
import math

import pytest

import swe
from granjet.errors import ConfigError
from studies import cases as C
from studies import runners as R
from studies import store as S
from studies.phase_diagram import make_study, run_sweep
from tests.swe import dpm_fixture

#: The tiny preset with one DPM point (the smoke scale): [DPM case, its partner, 2 swe cases].
POINT = (26.7, 0.04)


def _pair():
    study = make_study("tiny", dpm_points=[POINT], t_end=0.3)
    dpm, comp = study.cases[:2]
    assert dpm.model == "dpm" and comp.model == "swe"
    return study, dpm, comp


def test_partner_is_matched_to_its_dpm_case():
    _, dpm, comp = _pair()
    assert comp.matched_to == C.partner_ref(dpm) == "dpm-case:" + C.case_id(dpm)
    assert C.partner_id(comp) == C.case_id(dpm)
    assert C.partner_id(C.SweCase(26.7, 0.05)) is None
    with pytest.raises(ConfigError, match="matched_to"):
        C.SweCase(26.7, 0.05, matched_to=C.PARTNER_PREFIX)


def test_partner_must_have_run(tmp_path):
    _, _, comp = _pair()
    with pytest.raises(ConfigError, match="partner DPM case has not finished"):
        R.resolve_match(comp, tmp_path)


def test_paired_case_reads_its_partners_measured_flux(tmp_path):
    """A finished DPM partner (its run folder and record written here, with a flux of 37,000
    particles/s, unlike any funnel law's, and a coarse-grained phi of 0.55 in its record):
    the paired swe case's jet carries that flux, speed and radius and that phi."""
    _, dpm, comp = _pair()
    pdir = S.case_dir(tmp_path, dpm)
    # a run folder without its own metrics.json: phi must come from the DPM case's record
    dpm_fixture.write(pdir / "run", 26.7, rate=3.7e4, speed=0.8, radius=5e-3, phi=None,
                      t_end=0.3)
    S.write_json({"status": "done", "model": "dpm", "phi": 0.55,
                  "phi_source": "auto (5.5)"}, pdir / "metrics.json")
    rec = R.run_case(comp, tmp_path)
    m = rec["matched_to"]
    assert m["dpm_case_id"] == C.case_id(dpm) and m["run_dir"] == str(pdir / "run")
    assert m["phi"] == 0.55 and "partner's coarse-graining" in m["phi_source"]
    # the flux the fixture's diagnostics record, read independently of the runner: its
    # outlet counter over the steady half (the +-2 % wiggle of the fixture's rate averages to
    # within 2 %), as a bulk volume flux at the partner's phi
    d = 6.0e-4
    expect = swe.read_dpm_inputs(pdir / "run", phi=0.55)
    assert rec["volume_flux_m3_s"] == pytest.approx(expect.volume_flux, rel=1e-12)
    assert m["particle_flux_per_s"] == pytest.approx(3.7e4, rel=0.02)
    # the headline's inflow row: the shallow flow's own volume flux back in particles/s
    assert rec["inflow_particles_per_s"] == pytest.approx(m["particle_flux_per_s"], rel=1e-12)
    assert rec["phi"] == 0.55
    assert rec["volume_flux_m3_s"] == pytest.approx(3.7e4 * math.pi * d ** 3 / 6 / 0.55,
                                                    rel=0.02)
    # the column's speed and radius (+-1 %, +-2 % wiggles in the fixture)
    assert rec["impact_speed_m_s"] == pytest.approx(0.8, rel=0.01)
    assert rec["jet_radius_m"] == pytest.approx(5e-3, rel=0.02)
    # the funnel law would give several times more: the partner is not the geometry's jet
    assert rec["volume_flux_m3_s"] < 0.5 * swe.funnel_volume_flux(0.012, 0.55)
    on_disk = json.loads((S.case_dir(tmp_path, comp) / "metrics.json").read_text())
    assert on_disk["matched_to"] == json.loads(json.dumps(m))
    # measured as the particles are: through the kernel a reduction of the partner would use
    # (compare's default: it has no fields.nc yet), fields.nc keeping the shallow flow's own
    from compare.coarse_grain import CGParams, through_kernel
    from compare.metrics import shock_metrics
    from granjet.fields import read_fields
    k = CGParams()
    assert rec["measured_through_kernel"] == {"kernel": k.kernel, "width_m": k.width,
                                              "cutoff_m": k.cutoff}
    raw = read_fields(S.case_dir(tmp_path, comp) / "fields.nc")
    seen = shock_metrics(through_kernel(raw.isel(time=-1), k))[0].to_dict()
    assert on_disk["metrics"] == json.loads(json.dumps(seen, default=float))
    # a record of before that measurement is redone
    assert S.case_status(tmp_path, comp) == "done"
    del on_disk["measured_through_kernel"]
    S.write_json(on_disk, S.case_dir(tmp_path, comp) / "metrics.json")
    assert S.case_status(tmp_path, comp) == "broken"


def test_tiny_sweep_runs_the_partner_after_its_dpm_case(tmp_path):
    """The tiny preset with a smoke-scale DPM point through Dask: the paired swe case waits
    for its DPM partner and takes that run's measured outlet flux and its coarse-grained
    phi (both read back from the DPM case's own files)."""
    study, dpm, comp = _pair()
    res = run_sweep([dpm, comp], tmp_path, workers=2, progress=False, log=lambda *a: None)
    assert not res["failed"], res["failed"]
    drec = json.loads((S.case_dir(tmp_path, dpm) / "metrics.json").read_text())
    srec = json.loads((S.case_dir(tmp_path, comp) / "metrics.json").read_text())
    run_dir = S.case_dir(tmp_path, dpm) / "run"
    assert srec["matched_to"]["run_dir"] == str(run_dir)
    assert srec["matched_to"]["phi"] == drec["phi"]
    diag = swe.read_dpm_inputs(run_dir, phi=drec["phi"])
    assert srec["volume_flux_m3_s"] == pytest.approx(diag.volume_flux, rel=1e-12)
    assert srec["impact_speed_m_s"] == pytest.approx(diag.impact_speed, rel=1e-12)
