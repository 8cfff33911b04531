"""Scenario contract: schema validation, --set overrides, traces, docs generated from the schema."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from contract.errors import InputError
from teleop_app.impairment import NetworkConfig
from teleop_app.scenario import (
    SCHEMA,
    load_scenario,
    passivity_modes,
    schema_markdown,
)

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "scenarios").glob("*.toml"))

MINIMAL = """
[scenario]
name = "t"
duration_s = 1.0

[passivity]
mode = "off"

[[operator.keyframes]]
t = 0.0
thumb = [0.0, -0.03, 0.0]
index = [0.0, 0.03, 0.0]
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def error_of(path: Path, overrides: tuple[str, ...] = ()) -> str:
    with pytest.raises(InputError) as info:
        load_scenario(path, overrides)
    return str(info.value)


def test_shipped_scenarios_include_the_contract_set():
    names = {p.stem for p in SHIPPED}
    assert {"hold", "rigid_motion", "squeeze", "squeeze_wide", "delay_loss"} <= names


def _shipped(path: Path):
    """A scenario asking for a passivity mode not wired into the nodes yet is an input error
    by contract; it is expected to fail until the mode is wired (teleop_app.system)."""
    from passivity.config import PassivityConfig

    default = PassivityConfig().mode
    mode = tomllib.loads(path.read_text()).get("passivity", {}).get("mode", default)
    unwired = mode not in passivity_modes()
    return pytest.param(path, id=path.stem, marks=pytest.mark.xfail(
        unwired, reason=f"passivity mode {mode!r} not wired yet", raises=InputError, strict=True))


@pytest.mark.parametrize("path", [_shipped(p) for p in SHIPPED])
def test_shipped_scenarios_are_valid(path):
    s = load_scenario(path)
    assert s.scenario.duration_s > 0
    assert s.configs.trace.thumb.t[0] == 0.0
    assert isinstance(s.network, NetworkConfig)


def test_defaults_fill_every_key(tmp_path):
    s = load_scenario(write(tmp_path, MINIMAL))
    for table, keys in SCHEMA.items():
        assert set(s.as_dict()[table]) == set(keys)
    assert s.slave.fingers == ["thumb", "index", "middle"]
    assert s.scenario.seed == 0
    assert s.network == NetworkConfig()


@pytest.mark.parametrize(
    ("snippet", "key", "reason"),
    [
        ("[bogus]\nx = 1\n", "bogus", "unknown table"),
        ("[network]\ndelay = 5\n", "network.delay", "unknown key"),
        ('[network]\ndelay_ms = "5"\n', "network.delay_ms", "not a number"),
        ("[network]\ndelay_ms = true\n", "network.delay_ms", "not a number"),
        ("[network]\nloss = 1.5\n", "network.loss", "<= 1"),
        ("[network]\ndelay_ms = -1.0\n", "network.delay_ms", ">= 0"),
        ("[network]\njitter_ms = nan\n", "network.jitter_ms", "not a finite number"),
        ("[network]\ndelay_ms = inf\n", "network.delay_ms", "not a finite number"),
        ("[network]\noutages = [[2.0, 1.0]]\n", "network.outages[0]", "start < end"),
        ("[master]\nrate_hz = 999.5\n", "master.rate_hz", "whole number"),
        ("[master]\ninternal_forces = 1\n", "master.internal_forces", "true or false"),
        ("[master]\nmax_force_n = 20.0\n", "master.max_force_n", "<= 12"),
        ("[slave]\nrate_hz = 300\n", "slave.rate_hz", "does not divide"),
        ('[slave]\nfingers = ["thumb", "toe"]\n', "slave.fingers", "'toe' is not one of"),
        ('[slave]\nfingers = ["index", "middle"]\n', "slave.fingers", "needs the thumb"),
        ('[slave]\nhand = "shadow"\n', "slave.hand", "not one of dlr_hit_ii, soft_pinch"),
        ('[slave]\nhand = "soft_pinch"\nfingers = ["thumb", "index"]\n', "slave.fingers",
         "'thumb' is not a finger of soft_pinch"),
        ('[slave]\nhand = "soft_pinch"\nfingers = ["finger1"]\n', "slave.fingers",
         "both its fingers"),
        ('[slave]\nfingers = ["finger1", "finger2"]\n', "slave.fingers",
         "'finger1' is not a finger of dlr_hit_ii"),
        ('[slave]\nhand = "soft_pinch"\n[object]\nsize_m = 0.04\n', "object.size_m",
         "soft_pinch holds the object of its model"),
        ('[object]\nshape = "torus"\n', "object.shape", "not one of box, sphere"),
        ("[object]\nsize_m = 0.5\n", "object.size_m", "<= 0.08"),
        ("[object]\nmass_kg = 0.0\n", "object.mass_kg", "> 0"),
        ("[scenario.sub]\nx = 1\n", "scenario.sub", "unknown key"),
        ("[expect]\nsqueeze_r2_min = 2.0\n", "expect.squeeze_r2_min", "<= 1"),
        ("[expect]\ninternal_force_range_n = [3.0, 1.0]\n", "expect.internal_force_range_n",
         "start <= end"),
        ("[expect]\nobject_dropped = true\n", "expect.object_dropped", "unknown key"),
    ],
)
def test_invalid_values_name_file_key_and_reason(tmp_path, snippet, key, reason):
    path = write(tmp_path, MINIMAL + snippet)
    message = error_of(path)
    assert message.startswith(f"{path}: {key}: "), message
    assert reason in message


def test_duplicate_table_is_a_toml_error_naming_the_file(tmp_path):
    path = write(tmp_path, MINIMAL + "[scenario]\nseed = 2\n")
    assert error_of(path).startswith(f"{path}: not valid TOML")


def test_missing_file(tmp_path):
    assert "cannot read" in error_of(tmp_path / "none.toml")


def test_set_overrides_one_key_and_is_validated_the_same_way(tmp_path):
    path = write(tmp_path, MINIMAL)
    s = load_scenario(path, ["scenario.duration_s=4", "network.delay_ms=12.5",
                             "scenario.name=demo", 'slave.fingers=["thumb", "index"]'])
    assert s.scenario.duration_s == 4.0 and isinstance(s.scenario.duration_s, float)
    assert s.network.delay_ms == 12.5
    assert s.scenario.name == "demo"
    assert s.slave.fingers == ["thumb", "index"]
    assert s.overrides[0] == "scenario.duration_s=4"
    assert error_of(path, ("network.loss=2",)).startswith(f"{path}: network.loss: ")
    assert error_of(path, ("scenario.duration_s=nan",)).startswith(
        f"{path}: scenario.duration_s: ")
    assert error_of(path, ("network.nope=1",)).startswith(f"{path}: network.nope: unknown key")
    assert "expected table.key=value" in error_of(path, ("duration_s=4",))
    assert "expected table.key=value" in error_of(path, ("scenario.duration_s",))


def test_unimplemented_passivity_mode_is_an_input_error(tmp_path):
    from passivity.config import MODES

    assert "off" in passivity_modes()
    missing = [m for m in MODES if m not in passivity_modes()] or ["bogus"]
    path = write(tmp_path, MINIMAL)
    message = error_of(path, (f'passivity.mode="{missing[0]}"',))
    assert message.startswith(f"{path}: passivity.mode: ")


def test_keyframes_reach_the_operator_and_are_validated(tmp_path):
    text = MINIMAL + """
[[operator.keyframes]]
t = 2.0
thumb = [0.02, -0.03, 0.0]
index = [0.02, 0.01, 0.0]
"""
    trace = load_scenario(write(tmp_path, text)).configs.trace
    np.testing.assert_allclose(trace.thumb.at(1.0)[0], [0.01, -0.03, 0.0])  # mid-segment
    np.testing.assert_allclose(trace.index.at(5.0)[0], [0.02, 0.01, 0.0])  # held after

    bad_t = text.replace("t = 2.0", "t = 0.0")
    assert "operator.keyframes" in error_of(write(tmp_path, bad_t))
    bad_vec = text.replace("index = [0.02, 0.01, 0.0]", "index = [0.02, 0.01]")
    assert ": operator.keyframes[1].index: " in error_of(write(tmp_path, bad_vec))
    nan = text.replace("index = [0.02, 0.01, 0.0]", "index = [0.02, nan, 0.0]")
    assert "operator.keyframes[1].index[1]: nan is not a finite number" in error_of(
        write(tmp_path, nan))
    far = text.replace("index = [0.02, 0.01, 0.0]", "index = [0.02, 0.5, 0.0]")
    assert "operator.keyframes: " in error_of(write(tmp_path, far))
    assert "outside the index device's workspace" in error_of(write(tmp_path, far))
    extra = text.replace("t = 2.0", "t = 2.0\nmiddle = [0.0, 0.0, 0.0]")
    assert ": operator.keyframes[1].middle: unknown key" in error_of(write(tmp_path, extra))


def test_trace_csv_is_relative_to_the_scenario_and_validated(tmp_path):
    (tmp_path / "sub").mkdir()
    csv = "t,thumb_x,thumb_y,thumb_z,index_x,index_y,index_z\n0,0,-0.03,0,0,0.03,0\n" \
          "1,0.01,-0.03,0,0.01,0.03,0\n"
    (tmp_path / "sub" / "trace.csv").write_text(csv)
    text = MINIMAL.split("[[operator.keyframes]]")[0] + '[operator]\ntrace = "trace.csv"\n'
    s = load_scenario(write(tmp_path / "sub", text))
    np.testing.assert_allclose(s.configs.trace.thumb.at(1.0)[0], [0.01, -0.03, 0.0])

    scenario = tmp_path / "sub" / "s.toml"
    (tmp_path / "sub" / "trace.csv").write_text(csv.replace("1,0.01", "0,0.01"))
    assert f"{scenario}: operator.trace: " in error_of(scenario)
    assert "line 3" in error_of(scenario)
    (tmp_path / "sub" / "trace.csv").write_text(csv.replace("1,0.01", "1,abc"))
    assert "line 3: not all numbers" in error_of(scenario)
    (tmp_path / "sub" / "trace.csv").unlink()
    assert f"{scenario}: operator.trace: " in error_of(scenario)
    assert "cannot read" in error_of(scenario)


def test_trace_and_keyframes_exclude_each_other(tmp_path):
    both = MINIMAL + '[operator]\ntrace = "x.csv"\n'
    assert ": operator: give either `trace` or" in error_of(write(tmp_path, both))
    neither = load_scenario(write(tmp_path, MINIMAL.split("[[operator.keyframes]]")[0]))
    np.testing.assert_allclose(neither.configs.trace.thumb.at(0.0)[0],
                               neither.configs.master.thumb.base_p_Nm)


def test_configs_follow_the_tables(tmp_path):
    s = load_scenario(write(tmp_path, MINIMAL), [
        "master.internal_forces=false", "slave.rate_hz=500", "master.rate_hz=2000",
        "object.size_m=0.04", "master.virtual_walls=false"])
    c = s.configs
    assert c.slave.internal_forces is False and c.master.internal_forces is False
    assert c.slave.mapping_rate_hz == 500 and c.master.slave_rate_hz == 500
    assert c.master.thumb.rate_hz == c.master.index.rate_hz == 2000
    assert c.slave.object.size == 0.04 and not c.master.walls.enabled
    # the master's {N_s} orientation is the inverse of the slave's {N_m} -> {N_s} rotation
    from scipy.spatial.transform import Rotation
    R = Rotation.from_rotvec(c.master.Nm_rotvec_Ns).as_matrix() @ np.array(c.slave.R_Ns_Nm)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True))
def test_any_float_is_accepted_exactly_when_in_range(tmp_path_factory, value):
    path = write(tmp_path_factory.mktemp("h"), MINIMAL)
    ok = math.isfinite(value) and 0.0 <= value <= 1.0
    try:
        s = load_scenario(path, (f"network.loss={value!r}",))
    except InputError as exc:
        assert not ok, exc
        assert str(exc).startswith(f"{path}: network.loss: ")
    else:
        assert ok and s.network.loss == value


def test_docs_hold_the_generated_key_table():
    docs = (ROOT / "docs" / "scenarios.md").read_text()
    assert schema_markdown() in docs, "paste teleop_app.scenario.schema_markdown() into the docs"
    for table, keys in SCHEMA.items():
        for name in keys:
            assert re.search(rf"`{table}\.{name}`", docs)


def test_an_unwired_default_passivity_mode_is_never_a_silent_fallback(tmp_path):
    from passivity.config import PassivityConfig

    path = write(tmp_path, MINIMAL.replace('mode = "off"', ""))
    if PassivityConfig().mode in passivity_modes():
        assert load_scenario(path).passivity.mode == PassivityConfig().mode
    else:
        message = error_of(path)
        assert message.startswith(f"{path}: passivity.mode: ")
        assert "set passivity.mode explicitly" in message


# --- one vocabulary: the keys are the parts' declared fields ---------------------------------

#: The keys users script against: renaming one breaks their files and summary.json readers.
STABLE_KEYS = {
    "scenario": {"name", "duration_s", "seed"},
    "slave": {"hand", "fingers", "controller", "rate_hz", "grip_force_n",
              "squeeze_gain_n_per_m", "motion_scale", "rotation_scale", "torque_noise_nm",
              "ipc", "object_stiffness"},
    "object": {"shape", "size_m", "mass_kg", "friction"},
    "master": {"rate_hz", "internal_forces", "virtual_walls", "force_scale", "max_force_n",
               "wrench_cutoff_hz"},
    "operator": {"mass_kg", "stiffness_n_per_m", "damping_ns_per_m", "trace", "keyframes"},
    "network": {"delay_ms", "jitter_ms", "loss", "duplicate", "reorder", "outages"},
    "passivity": {"mode"},
    "expect": {"object_not_dropped", "drop_tolerance_m", "tracking_rms_max_m",
               "rendered_force_max_n", "internal_force_range_n", "squeeze_r2_min",
               "loop_late_share_max", "energy_ledger_margin_min_j", "tanks_never_negative",
               "velocity_rms_last_2s_max_m_s", "force_peak_growth_max_n",
               "contact_force_range_n", "contacts_kept", "object_angle_range_rad",
               "twist_tracking_rms_max_rad"},
}


def test_the_keys_are_stable():
    assert {table: set(keys) for table, keys in SCHEMA.items()} == STABLE_KEYS


def test_every_key_is_a_declared_field_with_help():
    import dataclasses

    for keys in SCHEMA.values():
        for key in keys.values():
            field = {f.name: f for f in dataclasses.fields(key.owner)}[key.field]
            assert field.metadata["param"] is key.param
            assert key.param.help, key.path
            default = (field.default if field.default_factory is dataclasses.MISSING
                       else field.default_factory())
            assert key.default == default


def _out_of_range(key) -> list[float]:
    p, out = key.param, []
    integer = key.type is int
    if p.lo is not None:
        out.append(p.lo if p.lo_open else p.lo - (1 if integer else 0.5 * max(abs(p.lo), 1e-3)))
    if p.hi is not None:
        out.append(p.hi if p.hi_open else p.hi + (1 if integer else 0.5 * max(abs(p.hi), 1e-3)))
    return out


BOUNDED = [pytest.param(key, value, id=f"{key.path}={value!r}")
           for keys in SCHEMA.values() for key in keys.values() for value in _out_of_range(key)]


@pytest.mark.parametrize(("key", "value"), BOUNDED)
def test_a_range_rule_lives_once_on_the_field(tmp_path, key, value):
    """The scenario and the part reject an out-of-range value with the same reason, the
    scenario under its key, the part under its field."""
    from contract.params import ParamError

    reason = key.param.reason(value)
    assert reason is not None
    path = write(tmp_path, MINIMAL)
    assert error_of(path, (f"{key.path}={value!r}",)) == f"{path}: {key.path}: {reason}"
    with pytest.raises(ParamError) as info:
        cfg = key.owner(**{key.field: value})
        getattr(cfg, "validate", lambda: None)()
    assert (info.value.owner, info.value.field, info.value.reason) == (key.owner, key.field,
                                                                       reason)


def test_object_size_is_checked_by_the_object_config_alone(tmp_path):
    from contract.params import ParamError
    from slave_hand.config import ObjectConfig

    with pytest.raises(ParamError, match=r"^object\.size: 0\.5 must be <= 0\.08$"):
        ObjectConfig(size=0.5).validate()
    path = write(tmp_path, MINIMAL)
    assert error_of(path, ("object.size_m=0.5",)) == f"{path}: object.size_m: 0.5 must be <= 0.08"


def test_a_wired_field_is_reported_under_the_key_that_set_it(tmp_path):
    path = write(tmp_path, MINIMAL)
    message = error_of(path, ("slave.rate_hz=500", "master.rate_hz=200"))
    assert message == f"{path}: slave.rate_hz: 500 Hz is above the master rate (200 Hz)"


def test_the_scenario_is_a_typed_frozen_dataclass(tmp_path):
    import dataclasses
    import typing

    from teleop_app.configs import SystemConfig
    from teleop_app.expect_config import ExpectConfig
    from teleop_app.scenario import RunConfig, Scenario

    hints = typing.get_type_hints(Scenario)
    assert hints["scenario"] is RunConfig and hints["network"] is NetworkConfig
    assert hints["expect"] is ExpectConfig and hints["configs"] is SystemConfig
    s = load_scenario(write(tmp_path, MINIMAL), ["expect.internal_force_range_n=[0.5, 4]"])
    assert s.expect.internal_force_range_n == (0.5, 4.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.scenario = None


def test_docs_key_table_is_exactly_the_generated_one():
    docs = (ROOT / "docs" / "scenarios.md").read_text()
    section = docs.split("\n## Every key\n", 1)[1]
    table = section[section.index("| key |"):]
    assert table == schema_markdown(), "regenerate the table (see docs/scenarios.md)"


def test_the_fingers_default_to_the_hands_and_show_resolved(tmp_path):
    s = load_scenario(write(tmp_path, MINIMAL + '\n[slave]\nhand = "soft_pinch"\n'))
    assert s.slave.fingers == ["finger1", "finger2"]
    assert s.configs.slave.fingers == ("finger1", "finger2")


@settings(max_examples=60, deadline=None)
@given(hand=st.sampled_from(["dlr_hit_ii", "soft_pinch"]),
       fingers=st.lists(st.sampled_from(["thumb", "index", "middle", "ring", "little",
                                         "finger1", "finger2"]), min_size=1, max_size=4))
def test_the_finger_rule_lives_on_the_field_per_hand(tmp_path_factory, hand, fingers):
    """A finger list is accepted exactly when the hand's rule (slave_hand.hand_specs) accepts
    it: the DLR hand needs the thumb and one more with a contact ray, the pinch its two
    fingers; anything else exits 2 naming slave.fingers and the reason."""
    from slave_hand.config import SlaveConfig
    from slave_hand.hand_specs import HANDS

    rays = SlaveConfig().contact_rays
    spec = HANDS[hand]
    ok = (len(set(fingers)) == len(fingers) and set(fingers) <= set(spec.fingers) and (
        ("thumb" in fingers and len(fingers) >= 2 and all(f in rays for f in fingers))
        if hand == "dlr_hit_ii" else len(fingers) == 2))
    text = MINIMAL + f'\n[slave]\nhand = "{hand}"\nfingers = {fingers!r}\n'.replace("'", '"')
    path = write(tmp_path_factory.mktemp("f"), text)
    if ok:
        assert list(load_scenario(path).configs.slave.fingers) == [
            f for f in spec.fingers if f in fingers]  # kept in hand order
    else:
        with pytest.raises(InputError, match=r"s\.toml: slave\.fingers: "):
            load_scenario(path)
