"""Grasping physics: the gripper closing on an object under it picks it up (mass and
torque on the plant), opening drops it; poor position or wrong shape fails, with a
success chance falling with offset; the bottle's water sloshes."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

from sav_offboard.frames import quat_to_euler
from sitl.battery import BatteryParams
from sitl.gripper_device import GripperModel, GripperParams
from sitl.objects import (
    GraspFailure,
    GraspOutcome,
    GraspWorld,
    GripperBase,
    GripperGeometry,
    ObjectParams,
    ObjectShape,
)
from sitl.plant import Plant
from sitl.scenario import Scenario, load_scenario
from sitl.vehicle import Terrain, VehicleParams

QUIET_GRIPPER = GripperParams(pressure_noise_std_kpa=0.0)


@functools.cache
def _quiet_scenario(name: str) -> Scenario:
    sc = load_scenario(name).without_noise()
    veh = dataclasses.replace(sc.vehicle, battery=BatteryParams(ideal=True))
    return dataclasses.replace(sc, vehicle=veh)


def setup(name: str, quality: float | None = None, seed: int = 0,
          offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
          base: GripperBase | None = None,
          ) -> tuple[Scenario, Plant, GraspWorld, str]:
    sc = _quiet_scenario(name)
    if quality is not None:
        sc = dataclasses.replace(
            sc, objects=tuple(dataclasses.replace(o, grip_quality=quality) for o in sc.objects))
    if base is not None:
        sc = dataclasses.replace(sc, gripper_geometry=dataclasses.replace(
            sc.gripper_geometry, base=base))
    obj = sc.objects[0].name
    terrain = Terrain(sc.vehicle, sc.env)
    world = GraspWorld(sc.objects, sc.gripper_geometry, terrain, np.random.default_rng(seed))
    p0 = world.grasp_point_ned(obj) + np.asarray(offset_m)
    plant = Plant(sc.vehicle, sc.env, np.random.default_rng(seed), p0_ned=tuple(p0))
    plant.settle_motors(plant.hover_motor_cmd())
    return sc, plant, world, obj


def close_gripper(plant: Plant, world: GraspWorld, gripper: GripperModel, pwm: int,
                  seconds: float, t0: float, fly: bool = True) -> tuple[float, list]:
    """Command ``pwm`` and run gripper and world; if ``fly``, also the plant, trimmed
    perfectly at every step (standing in for the flight controller)."""
    gripper.set_pwm(pwm)
    events = []
    dt = 0.01
    t = t0
    for _ in range(round(seconds / dt)):
        if fly:
            cmd = plant.hover_motor_cmd()
            plant.settle_motors(cmd)
            plant.step(cmd, dt)
        gripper.step(dt)
        t += dt
        events += world.step(plant, gripper.pressure_kpa, t)
    return t, events


def test_object_under_the_gripper_is_picked_up_on_closing_and_dropped_on_opening() -> None:
    sc, plant, world, obj = setup("grasp-tube", quality=1.0)
    m0 = plant.total_mass_kg
    gripper = GripperModel(QUIET_GRIPPER)
    t, events = close_gripper(plant, world, gripper, 1600, 1.0, 0.0)
    assert events == []  # 1 s after the command the fingers are not firm yet
    assert world.held == ()
    t, events = close_gripper(plant, world, gripper, 1600, 4.0, t)
    (ev,) = events
    assert ev.outcome is GraspOutcome.ATTACHED and ev.name == obj
    assert 1.0 < ev.t_s < 3.0  # inflation takes seconds
    assert world.held == (obj,)
    assert plant.total_mass_kg == pytest.approx(m0 + 0.113)
    # The object now hangs under the gripper and moves with the vehicle.
    held_at = world.object_pose_ned(obj, plant)
    assert held_at[2] > plant.state.p_ned[2] + 0.1

    t, events = close_gripper(plant, world, gripper, 1200, 3.0, t)
    (ev,) = events
    assert ev.outcome is GraspOutcome.RELEASED
    assert world.held == ()
    assert plant.total_mass_kg == pytest.approx(m0)
    (state,) = world.objects
    st_ = plant.state
    assert np.hypot(*(state.p_ned[:2] - st_.p_ned[:2])) < 0.03  # dropped where it was
    table_top = Terrain(sc.vehicle, sc.env).z_ned_at(*state.p_ned[:2])
    assert state.p_ned[2] == pytest.approx(table_top - 0.033)  # resting on the table
    assert state.surface == "table"


def test_a_held_off_centre_object_loads_the_vehicle_with_its_mass_and_torque() -> None:
    # The tube's 46 g load sits on its side (+y): holding it rolls an uncontrolled vehicle.
    _, plant, world, obj = setup("grasp-tube", quality=1.0)
    gripper = GripperModel(QUIET_GRIPPER)
    close_gripper(plant, world, gripper, 1600, 3.0, 0.0, fly=False)
    assert world.held == (obj,)
    c = plant.mass_properties.cog_frd_m
    assert c[1] > 0.001 and c[2] > 0.01  # the combined CoG moved right and down
    # Trim for the same mass hung on the centre line: the vertical balance is right, so
    # what remains is the tube's off-centre torque.
    twin = Plant(plant.vehicle, plant.env, np.random.default_rng(0),
                 p0_ned=tuple(plant.state.p_ned))
    off = plant.payloads[obj].offset_frd_m
    twin.attach_payload(obj, 0.113, (0.0, 0.0, off[2]))
    trim = twin.hover_motor_cmd()
    plant.settle_motors(trim)
    z0 = plant.state.p_ned[2]
    for _ in range(300):
        plant.step(trim, 0.001)
    roll, pitch, _ = quat_to_euler(plant.state.q_ned_frd)
    assert roll > 0.02
    assert abs(pitch) < 0.2 * roll
    assert abs(plant.state.p_ned[2] - z0) < 0.01
    assert not plant.on_ground


def test_an_object_far_away_is_not_attached() -> None:
    _, plant, world, _obj = setup("grasp-tube", quality=1.0, offset_m=(0.0, 0.5, 0.0))
    gripper = GripperModel(QUIET_GRIPPER)
    _, events = close_gripper(plant, world, gripper, 1600, 4.0, 0.0)
    (ev,) = events
    assert ev.outcome is GraspOutcome.FAILED and ev.reason is GraspFailure.NO_OBJECT
    assert world.held == ()
    assert plant.total_mass_kg == pytest.approx(plant.vehicle.mass_kg)


@pytest.mark.parametrize(("name", "offset", "base", "reason"), [
    ("grasp-tube", (0.0, 0.04, 0.0), None, GraspFailure.OFF_CENTRE),   # across: 22 mm room
    ("grasp-tube", (0.0, 0.0, -0.05), None, GraspFailure.TOO_HIGH),
    ("grasp-tube", (0.0, 0.0, 0.03), None, GraspFailure.TOO_LOW),
    ("grasp-tube", (0.0, 0.0, 0.0), GripperBase.X, GraspFailure.WRONG_SHAPE),
    ("grasp-sphere", (0.0, 0.0, 0.0), GripperBase.H, GraspFailure.WRONG_SHAPE),
    ("grasp-sphere", (0.06, 0.0, 0.0), None, GraspFailure.OFF_CENTRE),  # 55 mm room
])
def test_poor_position_or_wrong_shape_fails(
    name: str, offset: tuple[float, float, float], base: GripperBase | None,
    reason: GraspFailure
) -> None:
    _, plant, world, _obj = setup(name, quality=1.0, offset_m=offset, base=base)
    gripper = GripperModel(QUIET_GRIPPER)
    _, events = close_gripper(plant, world, gripper, 1600, 3.0, 0.0, fly=False)
    (ev,) = events
    assert (ev.outcome, ev.reason) == (GraspOutcome.FAILED, reason)
    assert world.held == ()


def test_the_sphere_tolerates_more_offset_than_the_tube() -> None:
    # X-base: (160 - 70) / 2 + 10 = 55 mm of radial room; the tube has 22 mm across.
    for name, ok in [("grasp-sphere", True), ("grasp-tube", False)]:
        _, plant, world, _obj = setup(name, quality=1.0, offset_m=(0.0, 0.03, 0.0))
        gripper = GripperModel(QUIET_GRIPPER)
        _, events = close_gripper(plant, world, gripper, 1600, 3.0, 0.0, fly=False)
        assert (events[0].outcome is GraspOutcome.ATTACHED) == ok


def _success_rate(name: str, offset: tuple[float, float, float], n: int = 300) -> float:
    wins = 0
    for seed in range(n):
        _, plant, world, _obj = setup(name, seed=seed, offset_m=offset)
        (ev,) = world.step(plant, 50.0, 0.0)
        wins += ev.outcome is GraspOutcome.ATTACHED
    return wins / n


def test_success_chance_follows_the_grip_quality_inside_the_opening_then_falls() -> None:
    # The bottle across: (90 - 60) / 2 = 15 mm of opening, then 10 mm of compliance.
    # 300 attempts each: a standard deviation of about 0.03 on each rate.
    centred = _success_rate("grasp-bottle", (0.0, 0.0, 0.0))
    inside = _success_rate("grasp-bottle", (0.0, 0.0125, 0.0))  # in the opening
    pushed = _success_rate("grasp-bottle", (0.0, 0.0200, 0.0))  # 5 of 10 mm pushed
    edge = _success_rate("grasp-bottle", (0.0, 0.0235, 0.0))    # 8.5 of 10 mm pushed
    assert centred == pytest.approx(0.75, abs=0.1)              # the bottle's quality
    assert inside == pytest.approx(0.75, abs=0.1)
    assert pushed == pytest.approx(0.75 * 0.5, abs=0.1)
    assert edge == pytest.approx(0.75 * 0.15, abs=0.06)
    assert edge < pushed < inside
    assert _success_rate("grasp-sphere", (0.0, 0.0, 0.0), 50) == 1.0

    def chance(name: str, offset: tuple[float, float, float]) -> float:
        _, plant, world, _obj = setup(name, offset_m=offset)
        (ev,) = world.step(plant, 50.0, 0.0)
        return ev.probability

    # X-base: (160 - 70) / 2 = 45 mm of radial opening, then 10 mm of compliance
    assert chance("grasp-sphere", (0.03, 0.03, 0.0)) == 1.0     # 42 mm off
    assert chance("grasp-sphere", (0.035, 0.035, 0.0)) == pytest.approx(
        (55 - 49.5) / 10, abs=0.01)                               # 4.5 of 10 mm pushed
    # the tube across: (90 - 66) / 2 = 12 mm of opening
    assert chance("grasp-tube", (0.0, 0.011, 0.0)) == pytest.approx(0.93)
    assert chance("grasp-tube", (0.0, 0.017, 0.0)) == pytest.approx(0.93 * 0.5, abs=0.01)


def test_an_attempt_is_deterministic_given_the_generator_and_pose() -> None:
    def outcomes(seed: int) -> list[tuple[GraspOutcome, GraspFailure | None]]:
        out = []
        for k in range(20):
            _, plant, world, _obj = setup("grasp-bottle", seed=seed * 1000 + k,
                                          offset_m=(0.0, 0.01, 0.0))
            (ev,) = world.step(plant, 50.0, 0.0)
            out.append((ev.outcome, ev.reason))
        return out

    assert outcomes(1) == outcomes(1)
    assert outcomes(1) != outcomes(2)


def test_one_attempt_per_closing() -> None:
    _, plant, world, _obj = setup("grasp-tube", quality=1.0, offset_m=(0.0, 0.5, 0.0))
    assert len(world.step(plant, 50.0, 0.0)) == 1
    assert world.step(plant, 59.0, 0.1) == []   # still closed: no new attempt
    assert world.step(plant, 10.0, 0.2) == []   # opened, nothing held
    assert len(world.step(plant, 50.0, 0.3)) == 1


def test_released_away_from_the_table_it_falls_to_the_floor() -> None:
    sc, plant, world, obj = setup("grasp-sphere", quality=1.0)
    gripper = GripperModel(QUIET_GRIPPER)
    close_gripper(plant, world, gripper, 1600, 3.0, 0.0, fly=False)
    assert world.held == (obj,)
    # Carry it 2 m north (placing the vehicle there stands in for the flight).
    moved = Plant(plant.vehicle, plant.env, np.random.default_rng(0),
                  p0_ned=tuple(plant.state.p_ned + np.array([2.0, 0.0, -0.5])))
    moved.attach_payload(obj, 0.161, plant.payloads[obj].offset_frd_m)
    (ev,) = world.step(moved, 0.0, 5.0)
    assert ev.outcome is GraspOutcome.RELEASED
    (state,) = world.objects
    assert state.surface == "floor"
    assert state.p_ned[2] == pytest.approx(Terrain(sc.vehicle, sc.env).floor_z_ned_m - 0.035)


def test_the_bottles_water_sloshes_and_pushes_the_vehicle() -> None:
    _, plant, world, obj = setup("grasp-bottle", quality=1.0)
    gripper = GripperModel(QUIET_GRIPPER)
    t, _ = close_gripper(plant, world, gripper, 1600, 3.0, 0.0, fly=False)
    assert world.held == (obj,)
    # A rigid twin: same masses, no moving water.
    twin = Plant(plant.vehicle, plant.env, np.random.default_rng(0),
                 p0_ned=tuple(plant.state.p_ned))
    twin.attach_payload(obj, 0.110, plant.payloads[obj].offset_frd_m)
    trim = plant.hover_motor_cmd()
    np.testing.assert_allclose(trim, twin.hover_motor_cmd(), atol=1e-12)
    # A roll doublet (right, then left to stop), then the trim: the water is set in motion
    # across the bottle by the gripper swinging under the CoG.
    right = [trim[0] - 0.03, trim[1] + 0.03, trim[2] + 0.03, trim[3] - 0.03]
    left = [trim[0] + 0.03, trim[1] - 0.03, trim[2] - 0.03, trim[3] + 0.03]
    for p in (plant, twin):
        p.settle_motors(trim)
    dt = 0.002
    swing = []
    for k in range(1000):
        cmd = right if k < 50 else left if k < 100 else trim
        for p in (plant, twin):
            p.step(cmd, dt)
        t += dt
        world.step(plant, gripper.pressure_kpa, t)
        swing.append(world.slosh_displacement_m(obj)[1])
    peak = max(abs(s) for s in swing)
    assert peak > 1e-3
    assert abs(quat_to_euler(plant.state.q_ned_frd)[0]) < 0.5  # still upright
    assert not np.allclose(plant.state.w_frd, twin.state.w_frd, atol=1e-3)
    # The slosh is damped: it dies down when the vehicle is left alone.
    assert max(abs(s) for s in swing[-100:]) < 0.5 * peak


def test_geometry_rules_need_consistent_thresholds() -> None:
    with pytest.raises(ValueError):
        GripperGeometry(close_threshold_kpa=10.0, release_threshold_kpa=20.0)
    with pytest.raises(ValueError):
        ObjectParams("x", ObjectShape.BOX, -1.0, (0.1, 0.1, 0.1), (0.0, 0.0))
    with pytest.raises(ValueError):
        GraspWorld([ObjectParams("a", ObjectShape.BOX, 0.1, (0.2, 0.05, 0.05), (0.0, 0.0)),
                    ObjectParams("a", ObjectShape.BOX, 0.1, (0.2, 0.05, 0.05), (1.0, 0.0))],
                   GripperGeometry(), Terrain(VehicleParams(), load_scenario("hover").env),
                   np.random.default_rng(0))
    assert math.isclose(GripperGeometry().reach_m, 0.09 * math.cos(math.radians(25.0)))
