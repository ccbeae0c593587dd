"""Scenario files: the shipped ones load and say what the paper did; bad files are
refused with the file and the key named."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from sav_offboard.harness.missions import mission_overlays
from sitl.battery import BatteryParams
from sitl.gripper_device import GripperParams
from sitl.mocap_model import MocapParams
from sitl.objects import GraspWorld, GripperBase, GripperGeometry
from sitl.payload import PayloadAction
from sitl.scenario import (
    ImuNoiseParams,
    ScenarioError,
    load_scenario,
    scenario_names,
)
from sitl.vehicle import EnvironmentParams, GroundParams, Terrain, VehicleParams
from sitl.wind import WindParams

SHIPPED = ["default", "hover", "circle-257g", "payload-634g", "grasp-tube", "grasp-sphere",
           "grasp-bottle"]


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_every_required_scenario_ships() -> None:
    assert set(SHIPPED) <= set(scenario_names())


def test_every_shipped_scenario_has_one_mission_in_the_daemon_config() -> None:
    # the scenario file is the world; what flies in it is written once, on the daemon's side
    assert set(mission_overlays()) == set(scenario_names())


@pytest.mark.parametrize("name", scenario_names())
def test_every_shipped_scenario_loads(name: str) -> None:
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.description
    assert sc.duration_s > 0
    assert sc.start_p_ned.shape == (3,)
    assert sc.fcu["MPC_THR_HOVER"] == 0.5
    assert mission_overlays()[name]["mission"]["kind"] in {"hover", "trajectory", "grasp"}


def test_hover_file_holds_the_code_defaults() -> None:
    # One source of truth: the file lists every parameter with the documented values.
    sc = load_scenario("hover")
    assert sc.vehicle == VehicleParams()
    assert sc.vehicle.battery == BatteryParams()
    assert sc.env == EnvironmentParams()
    assert sc.env.wind == WindParams()
    assert sc.env.ground == GroundParams()
    assert sc.noise.mocap == MocapParams()
    assert sc.noise.imu == ImuNoiseParams()
    assert sc.gripper == GripperParams()
    assert sc.gripper_geometry == GripperGeometry()
    assert sc.vehicle.mass_kg == 1.002
    assert 2 * sc.vehicle.arm_length_m == pytest.approx(0.385)


def test_default_is_hover() -> None:
    d, h = load_scenario("default"), load_scenario("hover")
    assert (d.vehicle, d.env, d.noise, d.fcu, d.seed) == (h.vehicle, h.env, h.noise, h.fcu,
                                                          h.seed)
    missions = mission_overlays()
    assert missions["default"] == missions["hover"]


def test_circle_257g_carries_the_load_off_centre_from_takeoff() -> None:
    sc = load_scenario("circle-257g")
    (ev,) = sc.payload_events
    assert ev.t_s == 0.0 and ev.action is PayloadAction.ATTACH
    assert ev.payload is not None and ev.payload.mass_kg == 0.257
    assert math.hypot(*ev.payload.offset_frd_m[:2]) > 0.02
    ref = mission_overlays()["circle-257g"]["mission"]["reference"]
    assert (ref["circle_radius_m"], ref["circle_speed_m_s"], ref["circle_altitude_m"],
            ref["circle_laps"]) == (1.8, 2.0, 1.0, 3.0)


def test_circle_257g_drag_is_circle_257g_with_px4_sihs_linear_drag() -> None:
    # SIH_KDV = 1.0 N/(m/s), -KDV * v in the world frame: the same on every body axis
    drag, base = load_scenario("circle-257g-drag"), load_scenario("circle-257g")
    assert drag.vehicle.drag_frd_n_s_m == (1.0, 1.0, 1.0)
    assert base.vehicle.drag_frd_n_s_m == (0.18, 0.18, 0.30)
    assert dataclasses.replace(drag.vehicle, drag_frd_n_s_m=base.vehicle.drag_frd_n_s_m) \
        == base.vehicle
    assert (drag.env, drag.noise, drag.payload_events, drag.seed) == (
        base.env, base.noise, base.payload_events, base.seed)
    missions = mission_overlays()
    assert missions["circle-257g-drag"] == missions["circle-257g"]


def test_payload_634g_adds_the_box_then_the_load_then_removes_them() -> None:
    sc = load_scenario("payload-634g")
    carried, peak = 0.0, 0.0
    masses = {}
    actions = []
    for ev in sc.payload_events:
        actions.append((ev.action, ev.name))
        if ev.payload is not None:
            masses[ev.name] = ev.payload.mass_kg
            carried += ev.payload.mass_kg
        else:
            carried -= masses[ev.name]
        peak = max(peak, carried)
    # The paper's "634 g" is not 337 + 257 = 594 g; the file keeps the parts' masses.
    assert peak == pytest.approx(0.337 + 0.257)
    assert carried == pytest.approx(0.0)
    assert actions[0] == (PayloadAction.ATTACH, "box-337g")
    assert [e.t_s for e in sc.payload_events] == sorted(e.t_s for e in sc.payload_events)


@pytest.mark.parametrize(("name", "obj", "mass", "base"), [
    ("grasp-tube", "tube", 0.113, GripperBase.H),
    ("grasp-sphere", "sphere", 0.161, GripperBase.X),
    ("grasp-bottle", "bottle", 0.110, GripperBase.H),
])
def test_grasp_scenarios_place_the_papers_objects_on_a_table(
    name: str, obj: str, mass: float, base: GripperBase
) -> None:
    sc = load_scenario(name)
    (o,) = sc.objects
    assert (o.name, o.mass_kg, sc.gripper_geometry.base) == (obj, mass, base)
    (table,) = sc.env.surfaces
    assert table.contains(*o.p_ne_m)
    world = GraspWorld(sc.objects, sc.gripper_geometry, Terrain(sc.vehicle, sc.env),
                       sc.rng("grasp"))
    # The mission's grasp point (the daemon's config) agrees with the grasping physics,
    # over the scenario's object.
    grasp = mission_overlays()[name]["mission"]["grasp"]
    np.testing.assert_allclose([*grasp["object_ne_m"], -grasp["grasp_altitude_m"]],
                               world.grasp_point_ned(obj), atol=1e-3)
    assert tuple(grasp["object_ne_m"]) == tuple(o.p_ne_m)
    if obj == "bottle":
        assert o.slosh is not None and o.slosh.mass_kg == 0.080


def test_load_by_path_and_extends_by_relative_path(tmp_path: Path) -> None:
    base = write(tmp_path, "version: 1\nextends: hover\nseed: 42\n", "base.yaml")
    child = write(tmp_path, "version: 1\nextends: base.yaml\nduration_s: 5.0\n", "child.yaml")
    sc = load_scenario(child)
    assert (sc.seed, sc.duration_s, sc.name) == (42, 5.0, "child")
    assert load_scenario(str(base)).seed == 42


def test_child_mappings_merge_and_lists_replace(tmp_path: Path) -> None:
    p = write(tmp_path, """
version: 1
extends: hover
vehicle:
  mass_kg: 1.1
  battery:
    capacity_mah: 3000.0
noise:
  mocap:
    dropouts: [[5.0, 6.5]]
""")
    sc = load_scenario(p)
    assert sc.vehicle.mass_kg == 1.1
    assert sc.vehicle.battery.capacity_mah == 3000.0
    assert sc.vehicle.battery.cells == 4  # merged, not replaced
    assert sc.noise.mocap.dropouts == ((5.0, 6.5),)
    assert sc.noise.mocap.freezes == () and sc.noise.mocap.spoofs == ()
    assert sc.vehicle.arm_length_m == VehicleParams().arm_length_m


@pytest.mark.parametrize(("body", "key"), [
    ("vehicle:\n  mas_kg: 1.0\n", "vehicle.mas_kg"),
    ("vehicle:\n  battery:\n    chemistry: lipo\n", "vehicle.battery.chemistry"),
    ("colour: red\n", "colour"),
    ("reference:\n  kind: hover\n", "reference"),  # the mission is the daemon's config
    ("gripper:\n  geometry:\n    bass: H\n", "gripper.geometry.bass"),
    ("objects:\n  - name: a\n    shape: box\n    mass_kg: 0.1\n    size_m: [0.2, 0.05, 0.05]\n"
     "    p_ne_m: [0, 0]\n    grip_quality: 1.0\n    colour: red\n", "objects[0].colour"),
])
def test_unknown_key_is_refused_naming_file_and_key(tmp_path: Path, body: str, key: str) -> None:
    p = write(tmp_path, "version: 1\nextends: hover\n" + body)
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    assert e.value.file == str(p.resolve())
    assert e.value.key == key
    assert "unknown key" in str(e.value)
    assert str(p.resolve()) in str(e.value) and key in str(e.value)


@pytest.mark.parametrize(("body", "key"), [
    ("vehicle:\n  mass_kg: -1.0\n", "vehicle.mass_kg"),
    ("vehicle:\n  mass_kg: heavy\n", "vehicle.mass_kg"),
    ("vehicle:\n  ground_effect: 1\n", "vehicle.ground_effect"),
    ("vehicle:\n  rotor_thrust_scale: [1.0, 1.0, 1.0]\n", "vehicle.rotor_thrust_scale"),
    ("env:\n  integration_step_s: 0.01\n", "env"),
    ("seed: 1.5\n", "seed"),
    ("gripper:\n  device:\n    pwm_rest_us: 1300\n", "gripper.device"),
    ("gripper:\n  geometry:\n    base: Y\n", "gripper.geometry.base"),
    ("noise:\n  mocap:\n    dropouts: [[3.0, 2.0]]\n", "noise.mocap.dropouts"),
    ("noise:\n  mocap:\n    freezes: [[3.0]]\n", "noise.mocap.freezes"),
    ("noise:\n  mocap:\n    spoofs: [{window: [1.0, 2.0], jump_m: [1, 0, 0]}]\n",
     "noise.mocap.spoofs"),
    ("fcu:\n  mpc_thr_hover: 0.5\n", "fcu.mpc_thr_hover"),
    ("fcu:\n  MPC_THR_HOVER: high\n", "fcu.MPC_THR_HOVER"),
    ("payload_events:\n  - t_s: 1.0\n    action: drop\n    name: x\n", "payload_events[0].action"),
])
def test_bad_value_is_refused_naming_file_and_key(tmp_path: Path, body: str, key: str) -> None:
    p = write(tmp_path, "version: 1\nextends: hover\n" + body)
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    assert e.value.file == str(p.resolve())
    assert e.value.key == key


def test_a_standalone_file_must_have_every_key(tmp_path: Path) -> None:
    text = (Path(__file__).resolve().parents[2] / "sitl/scenarios/hover.yaml").read_text()
    p = write(tmp_path, text.replace("  motor_tau_up_s: 0.030\n", ""))
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    assert e.value.key == "vehicle.motor_tau_up_s"
    assert "missing" in str(e.value)
    # ... and the full copy is accepted as is.
    assert load_scenario(write(tmp_path, text, "full.yaml")).vehicle == VehicleParams()


@pytest.mark.parametrize(("text", "key"), [
    ("extends: hover\n", "version"),
    ("version: 2\nextends: hover\n", "version"),
    ("version: 1\nextends: hover\nseed: [1\n", "<yaml>"),
    ("version: 1\nextends: hover\nseed: 1\nseed: 2\n", "<yaml>"),
    ("version: 1\nextends: no-such-scenario\n", "extends"),
    ("- 1\n- 2\n", "<top>"),
])
def test_malformed_files_are_refused(tmp_path: Path, text: str, key: str) -> None:
    p = write(tmp_path, text)
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    assert e.value.key == key


def test_circular_extends_is_refused(tmp_path: Path) -> None:
    write(tmp_path, "version: 1\nextends: b.yaml\n", "a.yaml")
    write(tmp_path, "version: 1\nextends: a.yaml\n", "b.yaml")
    with pytest.raises(ScenarioError, match="circular"):
        load_scenario(tmp_path / "a.yaml")


def test_unknown_name_lists_the_known_ones() -> None:
    with pytest.raises(ScenarioError, match="grasp-tube"):
        load_scenario("grasp-anvil")


def test_component_generators_are_seeded_and_independent() -> None:
    sc = load_scenario("hover")
    a1 = sc.rng("plant").standard_normal(4)
    a2 = sc.rng("plant").standard_normal(4)
    b = sc.rng("mocap").standard_normal(4)
    np.testing.assert_array_equal(a1, a2)
    assert not np.allclose(a1, b)


def test_without_noise_turns_every_error_off() -> None:
    sc = load_scenario("grasp-bottle").without_noise()
    assert sc.env.wind.gust_std_m_s == (0.0, 0.0, 0.0)
    assert sc.noise.mocap.pos_noise_std_m == 0.0 and sc.noise.mocap.latency_s == 0.0
    assert sc.noise.imu.accel_noise_std_m_s2 == 0.0
    assert sc.gripper.pressure_noise_std_kpa == 0.0
    assert sc.objects == load_scenario("grasp-bottle").objects
