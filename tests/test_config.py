"""Tests of the configuration system: schema, defaults, deep merge, validation messages."""

import copy
import math

import jsonschema
import pytest
import yaml

from fdem_core.config import (
    ConfigError,
    default_config,
    describe_key,
    dump_config,
    load_config,
    load_schema,
    schema_path,
    validate_config,
)


def _leaves(schema, path=()):
    """(dotted key, schema node) of every key of the vocabulary, sections included."""
    for key, node in schema.get("properties", {}).items():
        yield ".".join((*path, key)), node
        yield from _leaves(node, (*path, key))


def _write(tmp_path, text, name="run.yaml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# ----------------------------------------------------------------------------- schema


def test_schema_is_valid_draft_2020_12_and_refuses_unknown_keys_everywhere():
    schema = load_schema()
    assert schema_path().name == "config_schema.yaml" and schema_path().is_file()
    assert "2020-12" in schema["$schema"]
    jsonschema.Draft202012Validator.check_schema(schema)
    objects = [("<top>", schema)] + [(k, n) for k, n in _leaves(schema) if "properties" in n]
    assert len(objects) >= 11
    for key, node in objects:
        assert node.get("additionalProperties") is False, key
        assert sorted(node["required"]) == sorted(node["properties"]), key


def test_every_key_is_documented_with_type_default_and_unit():
    schema = load_schema()
    leaves = [(k, n) for k, n in _leaves(schema) if "properties" not in n or "default" in n]
    assert len(leaves) > 50
    for key, node in leaves:
        assert "type" in node, key
        assert "default" in node, key
        description = node.get("description", "")
        assert len(description) > 30, key
        # The default must itself be allowed by the node that documents it.
        jsonschema.Draft202012Validator(node).validate(node["default"])
        types = node["type"] if isinstance(node["type"], list) else [node["type"]]
        if {"number", "integer", "array"} & set(types) and "enum" not in node:
            assert "Unit:" in description, key
            assert "Range:" in description, key
    for key, node in _leaves(schema):
        assert "description" in node, key


def test_design_section_8_keys_are_all_present():
    cfg = default_config()
    expected = {
        "material": {"density", "youngs_modulus", "poisson_ratio"},
        "cohesive": {
            "tensile_strength", "cohesion", "friction_angle", "fracture_energy_mode_1",
            "fracture_energy_mode_2", "penalty_factor", "mixed_mode", "release_fraction",
        },
        "contact": {
            "normal_penalty_factor", "tangential_penalty_factor", "friction", "wall_friction",
            "damping_ratio",
        },
        "assembly": {
            "width", "height", "n_particles", "orientation", "gradation", "lloyd_iterations",
            "elements_per_diameter", "seed",
            "replicates", "target_void_ratio", "compaction_pressure", "compaction_friction",
            "seating_pressure",
        },
        "biaxial": {
            "confining_pressures", "final_axial_strain", "inertial_number", "lateral",
            "snapshot_axial_strains", "ramp_axial_strain", "quasi_static_kinetic_ratio",
            "quasi_static_unbalanced_ratio",
        },
        "crushing": {
            "shape", "diameter", "n_sides", "elements_per_diameter", "final_displacement",
            "inertial_number",
        },
        "solver": {
            "safety_factor", "hourglass_coefficient", "damping", "record_every",
            "checkpoint_every", "threads",
        },
        "analysis": {"force_chain_angle", "sieves", "residual_window", "dilatancy_window",
                     "axial_strain_step", "peak_window", "residual_dilatancy_tolerance"},
    }
    assert {section: set(cfg[section]) for section in cfg} == expected
    assert set(cfg["cohesive"]["mixed_mode"]) == {"law", "exponent"}
    assert set(cfg["solver"]["damping"]) == {"kind", "coefficient"}


# ----------------------------------------------------------------------------- defaults


def test_defaults_validate_and_match_design_section_9():
    cfg = default_config()
    assert validate_config(cfg) == cfg
    assert load_config() == cfg
    assert cfg["material"] == {"density": 2650.0, "youngs_modulus": 1e10, "poisson_ratio": 0.2}
    assert cfg["cohesive"]["tensile_strength"] == 5e6
    assert cfg["cohesive"]["cohesion"] == 1.5e7
    assert cfg["cohesive"]["friction_angle"] == 30.0
    assert cfg["cohesive"]["fracture_energy_mode_1"] == 20.0
    assert cfg["cohesive"]["fracture_energy_mode_2"] == 100.0
    assert cfg["cohesive"]["penalty_factor"] == 20.0
    assert cfg["cohesive"]["release_fraction"] == 0.5
    assert cfg["contact"]["normal_penalty_factor"] == 2.0
    assert cfg["contact"]["tangential_penalty_factor"] == 1.0
    assert (cfg["contact"]["friction"], cfg["contact"]["wall_friction"]) == (0.5, 0.0)
    assert cfg["contact"]["damping_ratio"] == 0.2
    assert cfg["biaxial"]["confining_pressures"] == [5e5, 1e6, 2e6]
    assert cfg["biaxial"]["final_axial_strain"] == 0.15
    assert cfg["biaxial"]["inertial_number"] == 5e-3
    assert cfg["biaxial"]["lateral"] == "rigid"
    assert cfg["biaxial"]["snapshot_axial_strains"] == [0.0, 0.02, 0.05, 0.1, 0.15]
    assert cfg["biaxial"]["ramp_axial_strain"] == 0.002
    assert cfg["biaxial"]["quasi_static_kinetic_ratio"] == 1.0
    assert cfg["biaxial"]["quasi_static_unbalanced_ratio"] == 0.01
    assert cfg["analysis"]["peak_window"] == 0.0025
    assert cfg["analysis"]["residual_dilatancy_tolerance"] == 3.0
    assert cfg["assembly"]["elements_per_diameter"] == 6
    assert cfg["assembly"]["n_particles"] is None and cfg["assembly"]["orientation"] == "random"
    assert cfg["assembly"]["gradation"] == {"d_min": 0.005, "d_max": 0.0125, "curve": "fuller",
                                            "exponent": 0.5, "sizes": None, "passing": None}
    assert cfg["assembly"]["target_void_ratio"] is None
    assert cfg["assembly"]["seating_pressure"] <= 0.01 * min(cfg["biaxial"]["confining_pressures"])
    assert cfg["crushing"] == {
        "shape": "disc", "diameter": 0.015, "n_sides": 8, "elements_per_diameter": 8,
        "final_displacement": 0.0015, "inertial_number": 5e-3,
    }
    assert cfg["solver"]["damping"] == {"kind": "stiffness", "coefficient": 0.05}
    assert cfg["solver"]["hourglass_coefficient"] == 0.667
    assert cfg["solver"]["safety_factor"] == 0.8
    assert (cfg["solver"]["record_every"], cfg["solver"]["checkpoint_every"]) == (200, 20000)
    assert cfg["solver"]["threads"] is None
    assert cfg["analysis"]["force_chain_angle"] == 45.0
    # The default strength parameters satisfy the Mohr-Coulomb/cut-off rule with a margin.
    c, phi = cfg["cohesive"]["cohesion"], math.radians(cfg["cohesive"]["friction_angle"])
    assert cfg["cohesive"]["tensile_strength"] < 0.5 * c / math.tan(phi)


def test_number_types_are_normalised():
    cfg = load_config(
        overrides={"material.youngs_modulus": 20000000000, "assembly.gradation": None,
                   "assembly.n_particles": 25.0}
    )
    assert type(cfg["material"]["youngs_modulus"]) is float
    assert type(cfg["assembly"]["n_particles"]) is int and cfg["assembly"]["n_particles"] == 25
    for section in default_config().values():
        for value in section.values():
            assert not isinstance(value, bool)


def test_numpy_values_in_overrides_become_builtin_numbers():
    np = pytest.importorskip("numpy")
    cfg = load_config(
        overrides={
            "biaxial.confining_pressures": np.geomspace(2.5e5, 4e6, 5),
            "assembly.seating_pressure": np.float64(2.5e3),
            "assembly.seed": np.int64(7),
        }
    )
    assert all(type(p) is float for p in cfg["biaxial"]["confining_pressures"])
    assert cfg["biaxial"]["confining_pressures"][-1] == pytest.approx(4e6)
    assert type(cfg["assembly"]["seed"]) is int and cfg["assembly"]["seed"] == 7
    dump_config(cfg)  # plain builtin types only: safe_dump would refuse NumPy scalars


def test_default_config_returns_an_independent_copy():
    first = default_config()
    first["biaxial"]["confining_pressures"].append(9e9)
    first["material"]["density"] = 1.0
    second = default_config()
    assert second["biaxial"]["confining_pressures"] == [5e5, 1e6, 2e6]
    assert second["material"]["density"] == 2650.0


# ----------------------------------------------------------------------------- YAML files


def test_yaml_file_round_trip(tmp_path):
    cfg = load_config(
        overrides={
            "biaxial": {"confining_pressures": [2.5e5, 4e6], "lateral": "flexible"},
            "assembly.seating_pressure": 2.5e3,
            "cohesive.mixed_mode.law": "power",
            "solver": {"threads": 2, "damping": {"kind": "local", "coefficient": 0.7}},
            "assembly.gradation": {"curve": "fuller", "exponent": 0.7, "d_min": 0.005},
            "material.youngs_modulus": 3.3e-9 * 1e19,
        }
    )
    path = tmp_path / "config.yaml"
    text = dump_config(cfg, path)
    assert path.read_text(encoding="utf-8") == text
    assert not [p for p in tmp_path.iterdir() if p.name != "config.yaml"]  # no temporary left
    loaded = load_config(path)
    assert loaded == cfg
    assert loaded["assembly"]["gradation"]["d_max"] == 0.0125  # the default gradation's
    assert yaml.safe_load(text) == cfg  # plain YAML, readable by any YAML library


def test_yaml_exponent_floats_without_dot_are_numbers(tmp_path):
    # PyYAML alone (YAML 1.1) would return the string '1e6' here.
    path = _write(tmp_path, "biaxial:\n  confining_pressures: [5e5, 1E6, 2.e+6, 4_000_000]\n")
    assert load_config(path)["biaxial"]["confining_pressures"] == [5e5, 1e6, 2e6, 4e6]


def test_empty_file_and_empty_sections_give_defaults(tmp_path):
    assert load_config(_write(tmp_path, "")) == default_config()
    assert load_config(_write(tmp_path, "material:\nsolver:\n", "b.yaml")) == default_config()


def test_file_that_is_not_a_mapping_or_not_yaml_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="mapping"):
        load_config(_write(tmp_path, "- 1\n- 2\n"))
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(_write(tmp_path, "material: {density: [\n", "bad.yaml"))
    with pytest.raises(FileNotFoundError):
        load_config(tmp_path / "missing.yaml")


# ----------------------------------------------------------------------------- deep merge


def test_deep_merge_keeps_untouched_defaults(tmp_path):
    path = _write(
        tmp_path,
        "cohesive:\n  tensile_strength: 4.0e+6\n  mixed_mode:\n    law: power\n"
        "biaxial:\n  confining_pressures: [1.0e+6]\n",
    )
    cfg = load_config(path)
    defaults = default_config()
    assert cfg["cohesive"]["tensile_strength"] == 4e6
    assert cfg["cohesive"]["mixed_mode"] == {
        "law": "power", "exponent": defaults["cohesive"]["mixed_mode"]["exponent"]
    }
    for key in defaults["cohesive"]:
        if key not in ("tensile_strength", "mixed_mode"):
            assert cfg["cohesive"][key] == defaults["cohesive"][key], key
    # A list replaces the default list as a whole (no element-wise merge).
    assert cfg["biaxial"]["confining_pressures"] == [1e6]
    assert {k: v for k, v in cfg["biaxial"].items() if k != "confining_pressures"} == {
        k: v for k, v in defaults["biaxial"].items() if k != "confining_pressures"
    }
    for section in ("material", "contact", "assembly", "crushing", "solver", "analysis"):
        assert cfg[section] == defaults[section], section


def test_overrides_apply_after_the_file_and_accept_dotted_keys(tmp_path):
    path = _write(tmp_path, "material:\n  density: 2700.0\n  poisson_ratio: 0.25\n")
    cfg = load_config(path, overrides={"material.density": 2500.0, "solver": {"threads": 1}})
    assert cfg["material"]["density"] == 2500.0
    assert cfg["material"]["poisson_ratio"] == 0.25
    assert cfg["material"]["youngs_modulus"] == 1e10
    assert cfg["solver"]["threads"] == 1
    assert cfg["solver"]["record_every"] == 200


# ----------------------------------------------------------------------------- refusals


@pytest.mark.parametrize(
    ("overrides", "key", "hint"),
    [
        ({"material": {"densty": 2650.0}}, "material.densty", "did you mean 'material.density'"),
        ({"solver.damping.kindd": "local"}, "solver.damping.kindd", "solver.damping.kind"),
        ({"bixial": {}}, "bixial", "biaxial"),
        ({"assembly.gradation": {"curv": "uniform"}}, "assembly.gradation.curv", "curve"),
    ],
)
def test_unknown_key_is_refused_and_named(overrides, key, hint):
    with pytest.raises(ConfigError) as info:
        load_config(overrides=overrides)
    assert info.value.key == key
    assert f"{key}: unknown key" in str(info.value)
    assert hint in str(info.value)


@pytest.mark.parametrize(
    ("overrides", "key", "allowed"),
    [
        ({"material.density": "heavy"}, "material.density", "number > 0"),
        ({"biaxial.confining_pressures": 1e6}, "biaxial.confining_pressures", "list of"),
        ({"biaxial.confining_pressures": [1e6, "2 MPa"]}, "biaxial.confining_pressures[1]", ""),
        ({"assembly.n_particles": 40.5}, "assembly.n_particles", "integer >= 1"),
        ({"solver.threads": True}, "solver.threads", "integer >= 1 or null"),
        ({"material": 3}, "material", "mapping"),
        ({"biaxial.lateral": "soft"}, "biaxial.lateral", "'rigid', 'flexible'"),
    ],
)
def test_wrong_type_is_refused_and_named(overrides, key, allowed):
    with pytest.raises(ConfigError) as info:
        load_config(overrides=overrides)
    assert info.value.key == key
    assert f"  - {key}: " in str(info.value)
    assert allowed in str(info.value)


@pytest.mark.parametrize(
    ("overrides", "key", "allowed"),
    [
        ({"biaxial.confining_pressures": [1e6, -5e5]}, "biaxial.confining_pressures[1]", "> 0"),
        ({"material.poisson_ratio": 0.5}, "material.poisson_ratio", "< 0.5"),
        ({"solver.safety_factor": 1.2}, "solver.safety_factor", "<= 1"),
        ({"crushing.n_sides": 2}, "crushing.n_sides", ">= 3"),
        ({"material.density": float("nan")}, "material.density", "finite"),
        ({"cohesive.penalty_factor": float("inf")}, "cohesive.penalty_factor", "finite"),
    ],
)
def test_out_of_range_value_is_refused_and_named(overrides, key, allowed):
    with pytest.raises(ConfigError) as info:
        load_config(overrides=overrides)
    assert info.value.key == key
    assert allowed in str(info.value)


def test_error_message_carries_the_key_documentation():
    with pytest.raises(ConfigError) as info:
        load_config(overrides={"biaxial.confining_pressures": [1e6, -5e5]})
    message = str(info.value)
    assert "biaxial.confining_pressures[1]: -500000 is out of range" in message
    assert "Unit: Pa" in message


def test_empty_pressure_grid_is_refused():
    with pytest.raises(ConfigError) as info:
        load_config(overrides={"biaxial.confining_pressures": []})
    assert info.value.key == "biaxial.confining_pressures"
    assert "at least 1" in str(info.value)


def test_duplicate_pressures_are_refused():
    with pytest.raises(ConfigError, match=r"biaxial\.confining_pressures: contains duplicates"):
        load_config(overrides={"biaxial.confining_pressures": [1e6, 1e6]})


def test_tensile_strength_must_lie_below_the_mohr_coulomb_apex():
    c, phi = 1.2e7, 35.0
    limit = c / math.tan(math.radians(phi))
    base = {"cohesive.cohesion": c, "cohesive.friction_angle": phi}
    below = load_config(overrides={**base, "cohesive.tensile_strength": limit * (1 - 1e-9)})
    assert below["cohesive"]["tensile_strength"] < limit
    for strength in (limit, limit * (1 + 1e-9), 3 * limit):
        with pytest.raises(ConfigError) as info:
            load_config(overrides={**base, "cohesive.tensile_strength": strength})
        assert info.value.key == "cohesive.tensile_strength"
        assert f"{limit:.6g}" in str(info.value)  # the message states the limit
    # With phi = 0 the envelope is flat (no apex): any tensile strength is consistent.
    load_config(overrides={"cohesive.friction_angle": 0.0, "cohesive.tensile_strength": 1e9})


def test_seating_pressure_is_at_most_one_percent_of_the_lowest_confining_pressure():
    ok = {"biaxial.confining_pressures": [2e6, 4e5], "assembly.seating_pressure": 4e3}
    assert load_config(overrides=ok)["assembly"]["seating_pressure"] == 4e3
    with pytest.raises(ConfigError) as info:
        load_config(overrides={**ok, "assembly.seating_pressure": 4.001e3})
    assert info.value.key == "assembly.seating_pressure"
    assert "4000 Pa" in str(info.value)


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        ({"biaxial.final_axial_strain": 0.1}, "biaxial.snapshot_axial_strains[4]"),
        ({"biaxial.snapshot_axial_strains": [0, 0.05, 0.02]}, "biaxial.snapshot_axial_strains[2]"),
        ({"analysis.residual_window": 0.2}, "analysis.residual_window"),
        ({"analysis.sieves": [0.01, 0.005]}, "analysis.sieves[1]"),
        ({"crushing.final_displacement": 0.015}, "crushing.final_displacement"),
        ({"solver.damping": {"kind": "local", "coefficient": 1.0}}, "solver.damping.coefficient"),
        ({"assembly.compaction_pressure": 1e3}, "assembly.compaction_pressure"),
        ({"assembly.gradation": {"d_min": 0.03}}, "assembly.gradation.d_min"),
        ({"assembly.gradation": {"curve": "table"}}, "assembly.gradation.sizes"),
        (
            {"assembly.gradation": {"curve": "table", "sizes": [0.01, 0.02], "passing": [0, 0.9]}},
            "assembly.gradation.passing[1]",
        ),
        (
            {"assembly.gradation": {"curve": "table", "sizes": [0.02, 0.01], "passing": [0, 1.0]}},
            "assembly.gradation.sizes[1]",
        ),
    ],
)
def test_cross_field_rules_name_the_key(overrides, key):
    with pytest.raises(ConfigError) as info:
        load_config(overrides=overrides)
    assert key in [problem_key for problem_key, _ in info.value.problems]
    assert f"{key}: " in str(info.value)


def test_valid_tabulated_gradation_is_accepted():
    table = {"curve": "table", "d_min": 0.01, "d_max": 0.02, "sizes": [0.01, 0.015, 0.02],
             "passing": [0.0, 0.4, 1.0]}
    cfg = load_config(overrides={"assembly.gradation": table})
    assert cfg["assembly"]["gradation"]["passing"] == [0.0, 0.4, 1.0]


def test_all_problems_are_reported_together():
    with pytest.raises(ConfigError) as info:
        load_config(overrides={"material.density": -1.0, "contact.frction": 0.3})
    keys = [key for key, _ in info.value.problems]
    assert keys == ["contact.frction", "material.density"]
    assert "2 problems" in str(info.value)


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)
    with pytest.raises(ValueError):
        validate_config({"material": {}})


def test_validate_config_refuses_an_incomplete_configuration():
    cfg = default_config()
    del cfg["solver"]["damping"]["kind"]
    with pytest.raises(ConfigError) as info:
        validate_config(cfg)
    assert info.value.key == "solver.damping.kind"
    assert "missing" in str(info.value)


# ----------------------------------------------------------------------------- describe_key


def test_describe_key_reports_documentation_limits_and_default():
    text = describe_key("cohesive.tensile_strength")
    assert text.splitlines()[0] == "cohesive.tensile_strength"
    assert "Unit: Pa" in text
    assert "allowed: number > 0" in text
    assert "default: 5e+06" in text
    assert "allowed: number >= 0 and < 90" in describe_key("cohesive.friction_angle")
    assert "keys: kind, coefficient" in describe_key("solver.damping")
    assert "Unit: Pa" in describe_key("biaxial.confining_pressures[2]")
    assert "default: null" in describe_key("solver.threads")


def test_describe_key_refuses_an_unknown_key():
    with pytest.raises(ConfigError, match="material.youngs_modulus"):
        describe_key("material.youngs_modul")
    with pytest.raises(TypeError):
        describe_key(3)


def test_loaded_config_is_independent_of_the_cached_schema():
    cfg = load_config()
    cfg["biaxial"]["confining_pressures"].clear()
    schema = load_schema()
    schema["properties"]["material"]["properties"]["density"]["default"] = -1.0
    assert load_config()["biaxial"]["confining_pressures"] == [5e5, 1e6, 2e6]
    assert copy.deepcopy(default_config())["material"]["density"] == 2650.0
