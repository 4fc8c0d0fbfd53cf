"""Configuration: TOML -> frozen dataclasses, validation with one clear error per problem."""
import dataclasses
import math

import pytest

from dpm import config as C


def test_defaults_are_the_thesis_steady_case():
    cfg = C.JetConfig()
    C.validate(cfg)
    assert cfg.species.diameter == 6e-4            # docs/design.md §2 correction
    # dt = t_c / 50 and 3 s -> 375,000 steps, as the thesis reports
    assert cfg.timestep == pytest.approx(8e-6, rel=1e-12)
    assert cfg.total_steps == 375_000
    g = cfg.gravity_vector
    assert g[0] == pytest.approx(9.81 * math.sin(math.radians(26.7)))
    assert g[2] == pytest.approx(-9.81 * math.cos(math.radians(26.7)))


@pytest.mark.parametrize("name", ["thesis-steady", "thesis-23deg", "thesis-29deg", "thesis-hf75",
                                  "thesis-kinetic", "thesis-driver", "quick", "smoke"])
def test_presets_load_and_validate(name):
    assert name in C.list_presets()
    cfg = C.load_config(preset=name)
    assert C.preset_description(name)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.funnel.n_rings = 3


def test_thesis_presets_match_tables():
    s = C.load_config(preset="thesis-steady")
    assert (s.domain.x, s.domain.y, s.domain.z) == ((-0.021, 0.25), (0.0, 0.15), (0.0, 0.069))
    assert (s.funnel.outlet_diameter, s.funnel.fall_height, s.funnel.n_rings) == (0.015, 0.05, 25)
    assert s.domain.inclination_deg == 26.7 and s.species.friction == 0.5
    k = C.load_config(preset="thesis-kinetic")
    assert ((k.species.friction, k.species.density, k.species.collision_time)
            == (0.8, 2400.0, 2.5e-4))
    assert k.species.gt_over_gn == 1.0 and k.domain.inclination_deg == 25.4
    assert (k.funnel.fall_height, k.funnel.outlet_diameter, k.funnel.n_rings) == (0.43, 0.017, 50)
    assert k.domain.x[1] - k.domain.x[0] == pytest.approx(0.60)
    assert k.domain.y[1] - k.domain.y[0] == pytest.approx(0.25)


@pytest.mark.parametrize("name, zeta, fall", [("thesis-23deg", 23.0, 0.05),
                                              ("thesis-29deg", 29.0, 0.05),
                                              ("thesis-hf75", 26.7, 0.075)])
def test_parameter_study_presets_differ_from_the_main_case_only_in_zeta_and_fall(name, zeta,
                                                                                fall):
    """Thesis §5.8: the main case's species, funnel and plate; the box holds the funnel."""
    s, c = C.load_config(preset="thesis-steady"), C.load_config(preset=name)
    assert c.domain.inclination_deg == zeta and c.funnel.fall_height == fall
    assert c.domain.z[1] - c.funnel.fall_height == pytest.approx(s.domain.z[1]
                                                                 - s.funnel.fall_height)
    same = dict(domain=dataclasses.replace(c.domain, inclination_deg=26.7, z=s.domain.z),
                funnel=dataclasses.replace(c.funnel, fall_height=0.05))
    assert dataclasses.replace(c, **same) == s


def test_file_and_overrides_layer_on_preset(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[funnel]\nfall_height = 0.055\n[run]\nduration = 0.5\n")
    cfg = C.load_config(f, preset="thesis-steady",
                        overrides=["run.duration=0.25", "base.rough=false"])
    assert cfg.funnel.fall_height == 0.055 and cfg.run.duration == 0.25 and cfg.base.rough is False
    assert cfg.funnel.n_rings == 25


def test_to_toml_round_trip(tmp_path):
    cfg = C.load_config(preset="quick", overrides=["output.flux_sections=[0.01, 0.02]"])
    p = tmp_path / "r.toml"
    p.write_text(C.to_toml(cfg))
    assert C.load_config(p) == cfg


def _errors(**sections):
    with pytest.raises(C.ConfigError) as e:
        C.config_from_dict(sections)
    return e.value.errors


def test_unknown_key_and_section():
    errs = _errors(funnel={"heigth": 0.05}, solver={"x": 1})
    assert any("funnel.heigth" in e and "fall_height" in e for e in errs)
    assert any("[solver]" in e for e in errs)


def test_wrong_types():
    errs = _errors(funnel={"n_rings": 2.5, "fall_height": "high"}, base={"rough": 1},
                   domain={"x": [0.0]})
    assert len(errs) == 4
    assert any("funnel.n_rings" in e and "integer" in e for e in errs)
    assert any("funnel.fall_height" in e and "number" in e for e in errs)
    assert any("base.rough" in e for e in errs)
    assert any("domain.x" in e for e in errs)


def test_out_of_range_names_value_and_range():
    errs = _errors(species={"restitution": 1.5}, domain={"inclination_deg": 95.0})
    assert any("species.restitution = 1.5" in e and "(0, 1]" in e for e in errs)
    assert any("domain.inclination_deg = 95" in e for e in errs)


def test_timestep_above_tc_over_10():
    errs = _errors(run={"timestep": 5e-5, "boundary_every": 5})   # t_c/10 = 4e-5
    assert len(errs) == 1 and "run.timestep" in errs[0] and "t_c/10" in errs[0]
    C.config_from_dict({"run": {"timestep": 4e-5, "boundary_every": 5}})  # the limit is allowed


def test_outlet_not_wider_than_two_particles():
    errs = _errors(funnel={"outlet_diameter": 1.2e-3})  # = 2 d
    assert any("funnel.outlet_diameter" in e and "two particle" in e for e in errs)


def test_funnel_outside_domain():
    errs = _errors(domain={"x": [-0.01, 0.25]})      # funnel top reaches x = -0.0184
    assert any("funnel does not fit in domain.x" in e for e in errs)
    errs = _errors(domain={"z": [0.0, 0.05]})        # funnel top at z = 0.06
    assert any("domain.z" in e for e in errs)
    errs = _errors(funnel={"origin_y": 0.3})
    assert any("funnel.origin_y" in e for e in errs)


def test_bad_override_syntax():
    with pytest.raises(C.ConfigError):
        C.parse_override("fall_height=0.1")
    with pytest.raises(C.ConfigError):
        C.parse_override("funnel.fall_height")
    assert C.parse_override("output.name=run1") == {"output": {"name": "run1"}}
    assert C.parse_override("domain.x=[0, 1]") == {"domain": {"x": [0, 1]}}


def test_unknown_preset_lists_available():
    with pytest.raises(C.ConfigError, match="smoke"):
        C.load_config(preset="nope")


def test_funnel_geometry_relations():
    cfg = C.JetConfig()
    g = C.funnel_geometry(cfg)
    d, z = cfg.species.diameter, cfg.zeta
    # the outlet ring's particle centres are D/2 + r from the axis; the top ring adds
    # (n_z - 1) d sin a
    assert g["ring_radii"][-1] == pytest.approx(0.0075 + 3e-4)
    assert (g["ring_radii"][0] - g["ring_radii"][-1]
            == pytest.approx(24 * d * math.sin(math.radians(60))))
    # "vertical" reference: the drop along gravity from the outlet to the plate is H_f
    ox, _, oz = g["outlet"]
    ix = g["impact"][0]
    assert math.hypot(ix - ox, oz) == pytest.approx(0.05, rel=1e-12)
    assert (ix - ox) / oz == pytest.approx(math.tan(z))
    n = C.funnel_geometry(C.config_from_dict({"funnel": {"fall_height_reference": "normal"}}))
    assert n["outlet"][2] == pytest.approx(0.05)
