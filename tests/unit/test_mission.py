"""The mission state machine, driven by a scripted world.

The world below is the smallest thing that answers the mission like an FCU, a vehicle and
a gripper would: it follows the reference exactly (so arrivals are decided by the plan,
not by a controller), honours requests on the next step, acknowledges gripper commands
after a delay and inflates over two seconds; fingers firm on the object pick it up, and
the observer's d_ned z then rises by the object's g dm / (m + dm). Faults are injected by
flipping its fields.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sav_offboard.config.mission import (
    GraspConfig,
    HoverConfig,
    MissionConfig,
    MissionKind,
    TakeoffConfig,
)
from sav_offboard.mission.machine import Mission
from sav_offboard.mission.types import (
    CommandMode,
    FailsafeReason,
    MissionInputs,
    MissionOutput,
    MissionState,
)

S = MissionState
F = FailsafeReason
DT_S = 0.02
GROUND_Z = -0.05  # the vehicle's origin stands 5 cm above the NED origin
LIFTOFF_SPEED_M_S = 0.1  # off the floor once the take-off's thrust ramp lifts it
SURFACE_Z = -0.6  # below this (NED z) over the object, the table's ground effect is felt


@dataclass
class World:
    """A scripted FCU + vehicle + gripper answering the mission's outputs."""

    t_s: float = 0.0
    p_ned: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, GROUND_Z]))
    v_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    fcu_connected: bool = True
    armed: bool = False
    in_offboard: bool = False
    estimator_ok: bool = True
    mocap_lost_at_s: float | None = None
    gripper_ok: bool = True
    gripper_refuses: set[int] = field(default_factory=set)
    gripper_delay_s: float = 0.1
    gripper_sent: int | None = None
    gripper_sent_t_s: float = 0.0
    applied_us: int | None = None
    failed_us: int | None = None
    pressure_kpa: float = 0.0
    inflate_kpa_s: float = 25.0
    solver_ok: bool = True
    at_thrust_limit: bool = False
    d_ned: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -0.3]))
    """The observer's d_ned with nothing held (a hover-thrust error makes it nonzero)."""
    observer: bool = True  # False: no estimate (d_ned None)
    holds_object: bool = True  # False: the fingers close on nothing
    object_d_z: float = 1.0  # what a held object adds to d_ned z, m/s^2
    surface_d_z: float = 0.0  # added below SURFACE_Z (ground effect over the table), m/s^2
    holding: bool = False
    accepts_offboard: bool = True
    accepts_arm: bool = True
    accepts_disarm: bool = True
    floor_z: float = GROUND_Z  # the ground (NED z, m); a higher floor makes touchdown fail
    offset_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    shutdown: bool = False
    fcu_landing: bool = False
    prearm_ok_at_s: float = 0.0  # the FCU's own pre-arm checks pass from then on
    spool_up_s: float = 0.0  # motors idle this long after arming (ArduPilot: 2 s)
    armed_t_s: float = math.nan
    # The FCU's land detector: landed after this long on the floor at idle (None: it
    # reports no landed state); land_mode_on_ground: it lands only in its own land mode.
    land_detect_s: float | None = 1.0
    land_mode_on_ground: bool = False
    idle_on_floor_s: float = 0.0
    hover_ratio: float = 1.0  # the true hover thrust over the configured one

    def inputs(self) -> MissionInputs:
        age = 0.01 if self.mocap_lost_at_s is None else self.t_s - self.mocap_lost_at_s + 0.01
        return MissionInputs(
            p_ned=self.p_ned.copy(), v_ned=self.v_ned.copy(), fcu_connected=self.fcu_connected,
            armed=self.armed, in_offboard=self.in_offboard, mocap_age_s=age,
            estimator_ok=self.estimator_ok, gripper_ok=self.gripper_ok,
            gripper_pressure_kpa=self.pressure_kpa, gripper_applied_us=self.applied_us,
            gripper_failed_us=self.failed_us, solver_ok=self.solver_ok,
            at_thrust_limit=self.at_thrust_limit,
            d_ned=self.observed_d(),
            shutdown_requested=self.shutdown, yaw_rad=0.0,
            fcu_prearm_ok=self.t_s >= self.prearm_ok_at_s,
            spooling=self.armed and self.t_s - self.armed_t_s < self.spool_up_s,
            landed=self.landed(), fcu_land_mode_on_ground=self.land_mode_on_ground,
        )  # fmt: skip

    def landed(self) -> bool | None:
        if self.land_detect_s is None:
            return None
        return not self.armed or self.idle_on_floor_s >= self.land_detect_s

    def observed_d(self) -> np.ndarray | None:
        if not self.observer:
            return None
        d = self.d_ned.copy()
        d[2] += (self.object_d_z if self.holding else 0.0) + (
            self.surface_d_z if self.p_ned[2] > SURFACE_Z else 0.0)
        return d

    def answer(self, out: MissionOutput, closed_us: int = 1600) -> None:
        """Apply the mission's output and advance to the next step."""
        t_next = self.t_s + DT_S
        if out.request_offboard and self.accepts_offboard:
            self.in_offboard = True
        if out.request_arm and self.accepts_arm and self.in_offboard and not self.armed:
            self.armed = True
            self.armed_t_s = self.t_s
        if out.request_disarm and (self.accepts_disarm or out.force_disarm):
            self.armed = False
        if out.request_land_fcu:
            self.in_offboard = False
            self.fcu_landing = True
        if out.command_mode is CommandMode.TRACK and out.reference is not None:
            r = out.reference.sample(t_next)
            self.p_ned = r.p_ned + self.offset_ned
            self.v_ned = r.v_ned.copy()
        elif out.command_mode is CommandMode.LIFTOFF:
            # the take-off's ramp: off the floor once its thrust passes the true hover's
            tk = TakeoffConfig()
            ramp = min(tk.liftoff_start + tk.liftoff_rate_s * out.liftoff_s, tk.liftoff_max)
            lifting = ramp >= self.hover_ratio
            self.v_ned = np.array([0.0, 0.0, -LIFTOFF_SPEED_M_S if lifting else 0.0])
            self.p_ned = self.p_ned + self.v_ned * DT_S
        elif self.fcu_landing and self.armed:
            self.v_ned = np.array([0.0, 0.0, 0.5])
            self.p_ned = self.p_ned + self.v_ned * DT_S
        else:
            self.v_ned = np.zeros(3)
        idle = out.command_mode is CommandMode.IDLE and out.idle_fraction >= 1.0
        if not idle or self.land_mode_on_ground:
            self.idle_on_floor_s = 0.0
        if self.p_ned[2] >= self.floor_z:  # on the floor: it stops there
            self.p_ned[2] = self.floor_z
            self.v_ned[2] = 0.0
            if idle and not self.land_mode_on_ground:
                self.idle_on_floor_s += DT_S
            if self.fcu_landing:
                self.armed = False  # the FCU's land mode disarms on touchdown
        if self.gripper_ok and out.gripper_pwm_us != self.gripper_sent:
            self.gripper_sent = out.gripper_pwm_us
            self.gripper_sent_t_s = self.t_s
        sent_for_s = self.t_s - self.gripper_sent_t_s
        if self.gripper_sent is not None and sent_for_s >= self.gripper_delay_s:
            if self.gripper_sent in self.gripper_refuses:
                self.failed_us = self.gripper_sent
            elif self.applied_us != self.gripper_sent:
                self.applied_us = self.gripper_sent
                self.failed_us = None
        rate = self.inflate_kpa_s if self.applied_us == closed_us else -4 * self.inflate_kpa_s
        self.pressure_kpa = min(max(self.pressure_kpa + rate * DT_S, 0.0), 50.0)
        if self.applied_us == closed_us and self.pressure_kpa >= 45.0 and self.holds_object:
            self.holding = True
        elif self.pressure_kpa < 15.0:
            self.holding = False  # released (dropped at the drop-off)
        self.t_s = t_next


Hook = Callable[[World, MissionOutput], None]


def fly(
    cfg: MissionConfig,
    world: World | None = None,
    hooks: list[Hook] | None = None,
    max_t_s: float = 200.0,
) -> tuple[list[MissionOutput], World]:
    """Step until done (or max_t_s); return every output and the world."""
    world = world or World()
    mission = Mission(cfg)
    outs: list[MissionOutput] = []
    while world.t_s < max_t_s:
        out = mission.step(world.t_s, world.inputs())
        outs.append(out)
        if out.done:
            break
        for hook in hooks or []:
            hook(world, out)
        world.answer(out, cfg.gripper_pwm.closed_us)
    return outs, world


def states(outs: list[MissionOutput]) -> list[MissionState]:
    seq: list[MissionState] = []
    for o in outs:
        if not seq or seq[-1] is not o.state:
            seq.append(o.state)
    return seq


def events(outs: list[MissionOutput]) -> list[FailsafeReason]:
    return [o.failsafe for o in outs if o.failsafe is not None]


def first(outs: list[MissionOutput], state: MissionState) -> MissionOutput:
    return next(o for o in outs if o.state is state)


def at_state(state: MissionState, action: Callable[[World], None], delay_s: float = 0.0) -> Hook:
    """A hook that runs ``action`` once, ``delay_s`` after the mission enters ``state``."""
    fired: dict[str, float] = {}

    def hook(world: World, out: MissionOutput) -> None:
        if out.state is state and "t" not in fired:
            fired["t"] = world.t_s
        if "t" in fired and "done" not in fired and world.t_s - fired["t"] >= delay_s:
            fired["done"] = 1.0
            action(world)

    return hook


# the geometry is spelled out so that the tests do not move with the packaged defaults
GRASP = MissionConfig(
    kind=MissionKind.GRASP,
    grasp=GraspConfig(object_ne_m=(1.0, 0.0), approach_altitude_m=1.0, grasp_altitude_m=0.4,
                      lift_altitude_m=1.0, dropoff_ne_m=(2.0, 0.0), release_altitude_m=1.0,
                      confirm_pressure_kpa=45.0),
)
HOVER = MissionConfig(kind=MissionKind.HOVER, hover=HoverConfig(duration_s=10.0))
TRAJECTORY = MissionConfig(kind=MissionKind.TRAJECTORY)
NOMINAL_GRASP = [
    S.PREFLIGHT, S.ARMING, S.TAKEOFF, S.GOTO_OBJECT, S.DESCEND, S.GRASP, S.LIFT,
    S.TRANSPORT, S.RELEASE, S.RETURN, S.LAND, S.TOUCHDOWN, S.DISARM, S.DONE,
]  # fmt: skip


def test_grasp_mission_lands_at_the_dropoff_when_asked() -> None:
    cfg = dataclasses.replace(
        GRASP, grasp=dataclasses.replace(GRASP.grasp, after_release="land")
    )
    outs, world = fly(cfg)
    assert outs[-1].done and not world.armed
    assert states(outs) == [s for s in NOMINAL_GRASP if s is not S.RETURN]
    land = [o for o in outs if o.state is S.LAND]
    ref = land[0].reference
    assert ref is not None
    np.testing.assert_allclose(ref.sample(land[0].t_s).p_ned[:2], cfg.grasp.dropoff_ne_m, atol=0.05)


def test_grasp_mission_nominal() -> None:
    outs, world = fly(GRASP)
    assert states(outs) == NOMINAL_GRASP
    assert events(outs) == []
    assert outs[-1].done and not world.armed
    # observer off on the ground; on in between; in take-off and landing only clear of
    # the ground (above takeoff.observer_height_m)
    for o in outs:
        if o.state in (S.TAKEOFF, S.LAND):
            continue
        expected = o.state in {S.GOTO_OBJECT, S.DESCEND, S.GRASP, S.LIFT, S.TRANSPORT,
                               S.RELEASE, S.RETURN}
        assert o.observer_on == expected, o.state
    takeoff = [o for o in outs if o.state is S.TAKEOFF]
    land = [o for o in outs if o.state is S.LAND]
    assert not takeoff[0].observer_on and takeoff[-1].observer_on
    assert land[0].observer_on and not land[-1].observer_on
    # gripper: open before take-off, closed from the grasp to the release, rest at the end
    pwm = {o.state: o.gripper_pwm_us for o in outs}
    assert pwm[S.PREFLIGHT] == pwm[S.TAKEOFF] == pwm[S.DESCEND] == 1200
    assert pwm[S.GRASP] == pwm[S.LIFT] == pwm[S.TRANSPORT] == 1600
    assert pwm[S.RELEASE] == pwm[S.RETURN] == 1200
    assert pwm[S.DONE] == 800
    # the grasp was held at the grasp point for at least hold_s after the gripper acked
    grasp = [o for o in outs if o.state is S.GRASP]
    assert grasp[-1].t_s - grasp[0].t_s >= GRASP.grasp.hold_s
    ref = grasp[-1].reference
    assert ref is not None
    np.testing.assert_allclose(ref.sample(grasp[-1].t_s).p_ned, [1.0, 0.0, -0.4], atol=1e-9)
    # requests only where they belong
    assert all(o.state is S.ARMING for o in outs if o.request_arm or o.request_offboard)
    assert all(o.state is S.DISARM for o in outs if o.request_disarm)
    assert not any(o.force_disarm or o.request_land_fcu for o in outs)
    # commanding: nothing before arming, idle on the ground, the controller in the air
    modes = {o.state: o.command_mode for o in outs}
    assert modes[S.PREFLIGHT] is CommandMode.NONE and outs[0].reference is None
    assert modes[S.ARMING] is CommandMode.IDLE and modes[S.DISARM] is CommandMode.IDLE
    assert modes[S.TRANSPORT] is CommandMode.TRACK and modes[S.DONE] is CommandMode.NONE


def test_reference_is_continuous_across_states() -> None:
    outs, _ = fly(GRASP)
    flying = [o for o in outs if o.command_mode is CommandMode.TRACK]
    p = np.array([o.reference.sample(o.t_s).p_ned for o in flying if o.reference])
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert steps.max() < 0.05  # m per 20 ms step: no jump anywhere in the plan


def test_takeoff_climbs_above_home_and_lands_back() -> None:
    outs, world = fly(GRASP)
    home = np.array([0.0, 0.0, GROUND_Z])
    take = first(outs, S.GOTO_OBJECT)
    assert take.reference is not None
    np.testing.assert_allclose(take.reference.sample(take.t_s).p_ned, [0, 0, -1.0], atol=1e-9)
    np.testing.assert_allclose(world.p_ned, home, atol=1e-9)


def test_hover_mission() -> None:
    outs, _ = fly(HOVER)
    assert states(outs) == [S.PREFLIGHT, S.ARMING, S.TAKEOFF, S.HOVER, S.LAND, S.TOUCHDOWN,
                            S.DISARM,
                            S.DONE]
    hover = [o for o in outs if o.state is S.HOVER]
    assert hover[-1].t_s - hover[0].t_s == pytest.approx(10.0, abs=2 * DT_S)
    assert all(o.gripper_pwm_us == 800 for o in outs)  # the gripper stays at rest


def test_trajectory_mission_flies_the_circle() -> None:
    outs, _ = fly(TRAJECTORY, max_t_s=300.0)
    assert states(outs) == [S.PREFLIGHT, S.ARMING, S.TAKEOFF, S.GOTO_START, S.TRAJECTORY,
                            S.RETURN, S.LAND, S.TOUCHDOWN, S.DISARM, S.DONE]
    circle = [o for o in outs if o.state is S.TRAJECTORY]
    p = np.array([o.reference.sample(o.t_s).p_ned for o in circle if o.reference])
    radius = np.hypot(p[:, 0], p[:, 1])
    np.testing.assert_allclose(radius, 1.8, atol=1e-9)
    np.testing.assert_allclose(p[:, 2], -1.0, atol=1e-9)
    speed = max(float(np.linalg.norm(o.reference.sample(o.t_s).v_ned))
                for o in circle if o.reference)
    assert speed == pytest.approx(2.0, rel=1e-3)


def test_preflight_waits_for_every_check_then_times_out() -> None:
    world = World(gripper_ok=False, mocap_lost_at_s=-10.0, estimator_ok=False, armed=True)
    outs, _ = fly(GRASP, world, max_t_s=150.0)
    assert set(outs[0].waiting_for) == {"mocap", "FCU estimator", "gripper link",
                                        "disarmed vehicle"}
    assert "waiting for" in outs[0].status_text
    assert states(outs) == [S.PREFLIGHT, S.ABORTED]
    assert events(outs) == [F.PREFLIGHT_TIMEOUT]
    assert outs[-1].t_s == pytest.approx(GRASP.preflight.timeout_s, abs=DT_S)
    assert all(o.command_mode is CommandMode.NONE for o in outs)


def test_preflight_waits_for_the_fcus_own_prearm_checks() -> None:
    world = World(prearm_ok_at_s=20.0)  # ArduPilot: ~23 s after boot with ARMING_CHECK 1
    outs, _ = fly(GRASP, world)
    assert "FCU pre-arm checks" in outs[0].waiting_for
    assert first(outs, S.ARMING).t_s >= 20.0 + GRASP.preflight.settle_s - DT_S
    assert states(outs) == NOMINAL_GRASP


def test_take_off_waits_for_the_motors_to_spin_up() -> None:
    world = World(spool_up_s=2.0)
    outs, w = fly(HOVER, world)
    assert first(outs, S.TAKEOFF).t_s - w.armed_t_s == pytest.approx(2.0, abs=2 * DT_S)
    spool = [o for o in outs if o.state is S.ARMING and o.t_s >= w.armed_t_s]
    assert spool and all(o.command_mode is CommandMode.IDLE for o in spool)
    assert not any(o.request_arm for o in spool[1:])


def test_preflight_waits_for_the_gripper_to_open() -> None:
    world = World(gripper_delay_s=3.0)
    outs, _ = fly(GRASP, world)
    arming = first(outs, S.ARMING)
    assert arming.t_s >= 3.0 + GRASP.preflight.settle_s - DT_S
    assert "gripper open" in outs[0].waiting_for


def test_mocap_loss_holds_then_resumes() -> None:
    lose = at_state(S.GOTO_OBJECT, lambda w: setattr(w, "mocap_lost_at_s", w.t_s), 1.0)
    back = at_state(S.HOLD, lambda w: setattr(w, "mocap_lost_at_s", None), 1.0)
    outs, _ = fly(GRASP, hooks=[lose, back])
    seq = states(outs)
    assert seq[:5] == [S.PREFLIGHT, S.ARMING, S.TAKEOFF, S.GOTO_OBJECT, S.HOLD]
    assert seq[5:] == NOMINAL_GRASP[3:]  # resumed the interrupted state, then the plan
    assert events(outs) == [F.MOCAP_LOST]
    hold = [o for o in outs if o.state is S.HOLD]
    # lost after more than the stale time, not at the first late sample
    lost_at = first(outs, S.GOTO_OBJECT).t_s + 1.0
    assert hold[0].t_s - lost_at == pytest.approx(GRASP.failsafe.mocap_stale_s, abs=2 * DT_S)
    assert hold[0].observer_on  # the interrupted state had it on
    p = {tuple(np.round(o.reference.sample(o.t_s).p_ned, 9)) for o in hold if o.reference}
    assert len(p) == 1  # holding one point


def test_take_off_resumed_after_a_mocap_hold_climbs_on_from_the_hold() -> None:
    # half-way up the climb (the ramp from 0.6 to 1.0 of the hover thrust takes 2.7 s,
    # the climb's minimum-jerk leg at 0.16 m/s on average 5.8 s)
    lose = at_state(S.TAKEOFF, lambda w: setattr(w, "mocap_lost_at_s", w.t_s), 6.0)
    back = at_state(S.HOLD, lambda w: setattr(w, "mocap_lost_at_s", None), 0.5)
    outs, _ = fly(HOVER, hooks=[lose, back])
    assert states(outs)[:6] == [S.PREFLIGHT, S.ARMING, S.TAKEOFF, S.HOLD, S.TAKEOFF, S.HOVER]
    hold = [o for o in outs if o.state is S.HOLD]
    held_z = hold[-1].reference.sample(hold[-1].t_s).p_ned[2]  # type: ignore[union-attr]
    assert held_z < GROUND_Z - 0.2  # in the air
    resumed = next(o for o in outs if o.state is S.TAKEOFF and o.t_s > hold[-1].t_s)
    z0 = resumed.reference.sample(resumed.t_s).p_ned[2]  # type: ignore[union-attr]
    assert z0 == pytest.approx(held_z, abs=0.01)  # not back at the floor
    flying = [o for o in outs if o.command_mode is CommandMode.TRACK and o.reference]
    p = np.array([o.reference.sample(o.t_s).p_ned for o in flying])  # type: ignore[union-attr]
    assert np.linalg.norm(np.diff(p, axis=0), axis=1).max() < 0.05


def test_mocap_loss_reported_per_loss_and_lands_when_not_back() -> None:
    lose1 = at_state(S.GOTO_OBJECT, lambda w: setattr(w, "mocap_lost_at_s", w.t_s), 0.5)
    back1 = at_state(S.HOLD, lambda w: setattr(w, "mocap_lost_at_s", None), 0.5)
    lose2 = at_state(S.TRANSPORT, lambda w: setattr(w, "mocap_lost_at_s", w.t_s), 0.5)
    outs, world = fly(GRASP, hooks=[lose1, back1, lose2])
    assert events(outs) == [F.MOCAP_LOST, F.MOCAP_LOST, F.MOCAP_TIMEOUT]
    seq = states(outs)
    assert seq[-6:] == [S.TRANSPORT, S.HOLD, S.LAND, S.TOUCHDOWN, S.DISARM, S.DONE]
    # it lands where it held, gripper still closed on the object until on the ground
    land = [o for o in outs if o.state is S.LAND]
    assert all(o.gripper_pwm_us == 1600 for o in land)
    assert not land[-1].observer_on and not world.armed


def test_fcu_link_lost_stops_commanding() -> None:
    cut = at_state(S.DESCEND, lambda w: setattr(w, "fcu_connected", False), 0.5)
    outs, _ = fly(GRASP, hooks=[cut])
    assert states(outs)[-2:] == [S.DESCEND, S.ABORTED]
    assert events(outs) == [F.FCU_LINK_LOST]
    last = outs[-1]
    assert last.done and last.command_mode is CommandMode.NONE and last.reference is None
    assert last.active_failsafe is F.FCU_LINK_LOST
    assert "FCU link lost" in last.status_text


def test_leaving_offboard_never_fights_the_pilot() -> None:
    takeover = at_state(S.TRANSPORT, lambda w: setattr(w, "in_offboard", False), 0.5)
    outs, _ = fly(GRASP, hooks=[takeover])
    assert states(outs)[-2:] == [S.TRANSPORT, S.ABORTED]
    assert events(outs) == [F.LEFT_OFFBOARD]
    last = outs[-1]
    assert last.command_mode is CommandMode.NONE and not last.request_offboard
    assert last.gripper_pwm_us == 1600  # a carried object is not dropped


def test_disarmed_in_flight_aborts() -> None:
    kill = at_state(S.GOTO_OBJECT, lambda w: setattr(w, "armed", False), 0.5)
    outs, _ = fly(GRASP, hooks=[kill])
    assert states(outs)[-1] is S.ABORTED and events(outs) == [F.DISARMED_IN_FLIGHT]


def test_solver_failure_lands_on_the_controller() -> None:
    def fail(w: World) -> None:
        w.solver_ok = False

    recover = at_state(S.LAND, lambda w: setattr(w, "solver_ok", True), 0.1)
    outs, _ = fly(GRASP, hooks=[at_state(S.GOTO_OBJECT, fail, 1.0), recover])
    assert states(outs)[-5:] == [S.GOTO_OBJECT, S.LAND, S.TOUCHDOWN, S.DISARM, S.DONE]
    assert events(outs) == [F.SOLVER_FAILED]
    land = first(outs, S.LAND)
    assert land.command_mode is CommandMode.TRACK  # the controller gives the safe command


def test_persistent_solver_failure_hands_landing_to_the_fcu() -> None:
    fail = at_state(S.LIFT, lambda w: setattr(w, "solver_ok", False), 0.5)
    outs, world = fly(GRASP, hooks=[fail])
    assert states(outs)[-4:] == [S.LIFT, S.LAND, S.FCU_LAND, S.DONE]
    assert events(outs) == [F.SOLVER_FAILED, F.SOLVER_FAILED_PERSISTENT]
    fcu = [o for o in outs if o.state is S.FCU_LAND]
    assert fcu[0].request_land_fcu
    assert fcu[0].t_s - first(outs, S.LAND).t_s == pytest.approx(
        GRASP.failsafe.solver_fail_max_s, abs=2 * DT_S)
    assert fcu[-1].command_mode is CommandMode.NONE  # out of offboard: hands off
    assert not world.armed


def test_more_than_the_vehicle_can_lift_lands_it() -> None:
    limit = at_state(S.GOTO_OBJECT, lambda w: setattr(w, "at_thrust_limit", True), 0.1)
    outs, world = fly(GRASP, hooks=[limit])
    assert states(outs)[-5:] == [S.GOTO_OBJECT, S.LAND, S.TOUCHDOWN, S.DISARM, S.DONE]
    assert events(outs) == [F.THRUST_LIMIT]
    assert first(outs, S.LAND).t_s - first(outs, S.GOTO_OBJECT).t_s == pytest.approx(
        0.1 + GRASP.failsafe.thrust_limit_s, abs=0.1)  # the hook and the inputs: a few ticks
    assert not world.armed


def test_a_moment_at_full_thrust_is_no_failsafe() -> None:
    on = at_state(S.GOTO_OBJECT, lambda w: setattr(w, "at_thrust_limit", True), 0.1)
    off = at_state(S.GOTO_OBJECT, lambda w: setattr(w, "at_thrust_limit", False), 1.5)
    outs, _ = fly(GRASP, hooks=[on, off])
    assert F.THRUST_LIMIT not in events(outs)


def test_shutdown_in_flight_lands_and_finishes() -> None:
    term = at_state(S.TRANSPORT, lambda w: setattr(w, "shutdown", True), 1.0)
    outs, world = fly(GRASP, hooks=[term])
    assert states(outs)[-5:] == [S.TRANSPORT, S.LAND, S.TOUCHDOWN, S.DISARM, S.DONE]
    assert events(outs) == [F.SHUTDOWN]
    assert not world.armed


def test_shutdown_on_the_ground() -> None:
    outs, _ = fly(GRASP, World(shutdown=True))
    assert states(outs) == [S.DONE] and events(outs) == [F.SHUTDOWN]
    term = at_state(S.ARMING, lambda w: setattr(w, "shutdown", True), 0.3)
    outs, world = fly(GRASP, hooks=[term])
    # not armed yet: DISARM has nothing to do and finishes in the same step
    assert states(outs) == [S.PREFLIGHT, S.ARMING, S.DONE] and not world.armed


def test_gripper_command_failure_abandons_the_grasp() -> None:
    outs, _ = fly(GRASP, World(gripper_refuses={1600}))
    seq = states(outs)
    assert seq[:6] == NOMINAL_GRASP[:6]
    assert seq[6:] == [S.RETURN, S.LAND, S.TOUCHDOWN, S.DISARM, S.DONE]
    assert events(outs) == [F.GRIPPER_FAILED]
    assert first(outs, S.RETURN).gripper_pwm_us == 1200
    ret = [o for o in outs if o.state is S.RETURN]
    # the return climbs straight up from the grasp point before flying home
    p = np.array([o.reference.sample(o.t_s).p_ned for o in ret if o.reference])
    climbing = p[:, 2] > -1.0 + 1e-6
    np.testing.assert_allclose(p[climbing, :2], [[1.0, 0.0]] * int(climbing.sum()), atol=1e-9)


def test_unanswered_gripper_command_is_a_failure() -> None:
    world = World()
    silence = at_state(S.GRASP, lambda w: setattr(w, "gripper_delay_s", 1e9))
    outs, _ = fly(GRASP, world, hooks=[silence])
    assert events(outs) == [F.GRIPPER_FAILED]
    grasp = [o for o in outs if o.state is S.GRASP]
    assert grasp[-1].t_s - grasp[0].t_s == pytest.approx(GRASP.grasp.ack_timeout_s, abs=DT_S)


def test_grasp_not_confirmed_without_pressure() -> None:
    outs, _ = fly(GRASP, World(inflate_kpa_s=2.0))  # leaks: stays below 30 kPa in time
    assert events(outs) == [F.GRASP_NOT_CONFIRMED]
    assert S.LIFT not in states(outs)
    grasp = [o for o in outs if o.state is S.GRASP]
    g = GRASP.grasp
    assert grasp[-1].t_s - grasp[0].t_s >= g.hold_s + g.confirm_timeout_s


def test_gripper_link_lost_before_grasp_abandons() -> None:
    cut = at_state(S.DESCEND, lambda w: setattr(w, "gripper_ok", False), 0.3)
    outs, _ = fly(GRASP, hooks=[cut])
    assert events(outs) == [F.GRIPPER_LOST]
    assert states(outs)[-6:] == [S.DESCEND, S.RETURN, S.LAND, S.TOUCHDOWN, S.DISARM, S.DONE]


def test_gripper_link_lost_while_carrying_is_reported_once_and_carried_on() -> None:
    cut = at_state(S.LIFT, lambda w: setattr(w, "gripper_ok", False), 0.3)
    outs, _ = fly(GRASP, hooks=[cut])
    # it keeps the object, flies to the drop-off, cannot release it, returns and lands
    assert states(outs)[6:] == [S.LIFT, S.TRANSPORT, S.RELEASE, S.RETURN, S.LAND, S.TOUCHDOWN,
                                S.DISARM,
                                S.DONE]
    assert events(outs) == [F.GRIPPER_LOST, F.GRIPPER_FAILED]
    assert first(outs, S.TRANSPORT).gripper_pwm_us == 1600


def _confirmed(world: World, cfg: MissionConfig = GRASP) -> tuple[bool, list[MissionOutput]]:
    mission = Mission(cfg)
    outs: list[MissionOutput] = []
    while world.t_s < 200.0:
        out = mission.step(world.t_s, world.inputs())
        outs.append(out)
        if out.done:
            break
        world.answer(out, cfg.gripper_pwm.closed_us)
    return mission.grasp_confirmed, outs


def test_a_grasp_counts_only_when_the_added_mass_shows() -> None:
    world = World()
    ok, outs = _confirmed(world)
    assert ok and states(outs) == NOMINAL_GRASP and events(outs) == []
    assert not world.holding  # carried, then released
    # not confirmed before the lift has shown the mass
    mission = Mission(GRASP)
    w2 = World()
    while w2.t_s < 200.0:
        out = mission.step(w2.t_s, w2.inputs())
        assert mission.grasp_confirmed == (out.state not in NOMINAL_GRASP[:7])
        if out.state is S.TRANSPORT:
            break
        w2.answer(out, GRASP.gripper_pwm.closed_us)
    # it hovered above the object for the baseline before descending
    goto = [o for o in outs if o.state is S.GOTO_OBJECT]
    ref = goto[-1].reference
    assert ref is not None
    held = [o for o in goto if np.allclose(ref.sample(o.t_s).p_ned, [1.0, 0.0, -1.0])]
    assert held[-1].t_s - held[0].t_s >= GRASP.grasp.confirm_window_s - DT_S
    # and averaged at the lift altitude before flying on
    lift = [o for o in outs if o.state is S.LIFT]
    assert lift[-1].t_s - lift[0].t_s >= GRASP.grasp.confirm_window_s


def test_fingers_closed_on_nothing_abandon_the_grasp_and_land() -> None:
    # The pressure rises as high as with an object: only the missing mass tells. The
    # table's ground effect (felt at the grasp point) must not pass for one either.
    ok, outs = _confirmed(World(holds_object=False, surface_d_z=-0.6))
    assert not ok
    assert events(outs) == [F.GRASP_NOT_CONFIRMED]
    assert S.LIFT in states(outs) and S.TRANSPORT not in states(outs)
    assert states(outs)[-6:] == [S.LIFT, S.RETURN, S.LAND, S.TOUCHDOWN, S.DISARM, S.DONE]
    lift = [o for o in outs if o.state is S.LIFT]
    g = GRASP.grasp
    assert lift[-1].t_s - lift[0].t_s >= g.confirm_timeout_s  # it waited for the mass
    assert first(outs, S.RETURN).gripper_pwm_us == GRASP.gripper_pwm.open_us
    assert outs[-1].done and outs[-1].active_failsafe is F.GRASP_NOT_CONFIRMED


@pytest.mark.parametrize(("base_d_z", "holds", "confirmed"), [
    (0.8, False, False),   # d_ned z high all along (a heavy vehicle): no object
    (-1.0, True, True),    # d_ned z low all along: it rises to 0.0 with the object
    (-1.0, False, False),
])
def test_it_is_the_rise_of_d_z_that_counts(base_d_z: float, holds: bool,
                                            confirmed: bool) -> None:
    world = World(d_ned=np.array([0.0, 0.0, base_d_z]), holds_object=holds)
    ok, outs = _confirmed(world)
    assert ok == confirmed == (S.TRANSPORT in states(outs))
    assert events(outs) == ([] if confirmed else [F.GRASP_NOT_CONFIRMED])


def test_a_noisy_observer_still_tells_held_from_empty() -> None:
    # d_ned z with 0.15 m/s^2 of white noise per step and a 0.1 m/s^2 wander (seeded)
    for holds in (True, False):
        rng = np.random.default_rng(7)
        world = World(holds_object=holds)
        base = world.d_ned.copy()

        def noisy(w: World, out: MissionOutput, base: np.ndarray = base,
                  rng: np.random.Generator = rng) -> None:
            w.d_ned = base + np.array([0.0, 0.0, 0.15 * rng.standard_normal()
                                       + 0.1 * math.sin(0.5 * w.t_s)])

        outs, _ = fly(GRASP, world, hooks=[noisy])
        assert (S.TRANSPORT in states(outs)) == holds


def test_without_an_observer_a_grasp_is_never_confirmed() -> None:
    ok, outs = _confirmed(World(observer=False))
    assert not ok and events(outs) == [F.GRASP_NOT_CONFIRMED]


def test_added_mass_check_off_trusts_the_pressure() -> None:
    cfg = dataclasses.replace(
        GRASP, grasp=dataclasses.replace(GRASP.grasp, confirm_added_mass_m_s2=None))
    ok, outs = _confirmed(World(holds_object=False), cfg)
    assert ok and S.TRANSPORT in states(outs) and events(outs) == []


def test_added_mass_window_must_fit_in_the_timeout() -> None:
    with pytest.raises(ValueError, match="confirm_timeout_s"):
        GraspConfig(confirm_window_s=3.0, confirm_timeout_s=2.0)
    with pytest.raises(ValueError, match="confirm_window_s"):
        GraspConfig(confirm_window_s=0.0)
    GraspConfig(confirm_window_s=3.0, confirm_timeout_s=2.0, confirm_added_mass_m_s2=None)


def test_arming_refused_gives_up_and_disarms() -> None:
    outs, _ = fly(GRASP, World(accepts_arm=False))
    assert states(outs) == [S.PREFLIGHT, S.ARMING, S.DISARM, S.DONE]
    assert events(outs) == [F.ARMING_FAILED]
    arming = [o for o in outs if o.state is S.ARMING]
    # the idle stream runs before offboard is asked for
    assert arming[0].command_mode is CommandMode.IDLE and not arming[0].request_offboard
    assert any(o.request_offboard for o in arming) and any(o.request_arm for o in arming)


def test_touchdown_not_detected_hands_over_to_the_fcu() -> None:
    # a floor 30 cm higher than at take-off (landing on a box): the vehicle stops there
    floor = at_state(S.LAND, lambda w: setattr(w, "floor_z", -0.35))
    outs, _ = fly(HOVER, hooks=[floor])
    assert states(outs)[-3:] == [S.LAND, S.FCU_LAND, S.DONE]
    assert events(outs) == [F.LAND_NOT_DETECTED]


def test_refused_disarm_is_forced() -> None:
    outs, world = fly(HOVER, World(accepts_disarm=False))
    assert events(outs) == [F.DISARM_FORCED]
    disarm = [o for o in outs if o.state is S.DISARM]
    forced = next(o for o in disarm if o.force_disarm)
    assert forced.t_s - disarm[0].t_s == pytest.approx(HOVER.disarm.timeout_s, abs=DT_S)
    assert not world.armed and outs[-1].state is S.DONE


def test_target_not_reached_lands() -> None:
    push = at_state(S.GOTO_OBJECT, lambda w: setattr(w, "offset_ned", np.array([0.5, 0, 0])))
    outs, _ = fly(GRASP, hooks=[push])
    assert events(outs) == [F.TARGET_NOT_REACHED]
    assert states(outs)[-5:] == [S.GOTO_OBJECT, S.LAND, S.TOUCHDOWN, S.DISARM, S.DONE]


def test_estimator_loss_lands() -> None:
    bad = at_state(S.HOVER, lambda w: setattr(w, "estimator_ok", False), 1.0)
    outs, _ = fly(HOVER, hooks=[bad])
    assert events(outs) == [F.ESTIMATOR_LOST]
    assert states(outs)[-5:] == [S.HOVER, S.LAND, S.TOUCHDOWN, S.DISARM, S.DONE]


def test_non_finite_estimate_counts_as_estimator_lost() -> None:
    def corrupt(w: World) -> None:
        w.offset_ned = np.array([math.nan, 0.0, 0.0])

    outs, _ = fly(HOVER, hooks=[at_state(S.HOVER, corrupt, 1.0)], max_t_s=60.0)
    assert events(outs)[0] is F.ESTIMATOR_LOST
    land = first(outs, S.LAND)
    assert land.reference is not None
    p = land.reference.sample(land.t_s).p_ned
    np.testing.assert_allclose(p, [0.0, 0.0, -1.0], atol=1e-6)  # lands from the last good


def test_grasp_hold_below_five_seconds_is_rejected() -> None:
    with pytest.raises(ValueError, match="hold_s"):
        GraspConfig(hold_s=2.0)


FAULTS = ["mocap", "fcu", "offboard", "solver", "estimator", "gripper", "shutdown", "mocap_back"]


@settings(max_examples=25, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(
    kind=st.sampled_from(list(MissionKind)),
    schedule=st.lists(st.tuples(st.floats(0.0, 60.0), st.sampled_from(FAULTS)), max_size=4),
)
def test_any_fault_schedule_ends_safely(
    kind: MissionKind, schedule: list[tuple[float, str]]
) -> None:
    cfg = dataclasses.replace(GRASP, kind=kind)
    pending = sorted(schedule)

    def inject(world: World, out: MissionOutput) -> None:
        while pending and world.t_s >= pending[0][0]:
            _, fault = pending.pop(0)
            if fault == "mocap":
                world.mocap_lost_at_s = world.t_s
            elif fault == "mocap_back":
                world.mocap_lost_at_s = None
            elif fault == "fcu":
                world.fcu_connected = False
            elif fault == "offboard":
                world.in_offboard = False
            elif fault == "solver":
                world.solver_ok = False
            elif fault == "estimator":
                world.estimator_ok = False
            elif fault == "gripper":
                world.gripper_ok = False
            elif fault == "shutdown":
                world.shutdown = True

    outs, _ = fly(cfg, hooks=[inject], max_t_s=400.0)
    assert outs[-1].done, states(outs)
    reasons = events(outs)
    repeated = [r for r in set(reasons) if reasons.count(r) > 1 and r is not F.MOCAP_LOST]
    assert repeated == []  # each reason once (a mocap loss once per loss)
    for o in outs:
        if o.state is S.ABORTED:
            assert o.command_mode is CommandMode.NONE
        if o.request_arm:
            assert o.state is S.ARMING
        if o.reference is not None:
            r = o.reference.sample(o.t_s)
            assert np.all(np.isfinite(r.p_ned)) and math.isfinite(r.yaw_rad)


def test_landing_ramps_to_idle_and_disarms_only_once_the_fcu_reports_landed() -> None:
    outs, world = fly(HOVER, World(land_detect_s=1.0))
    assert states(outs)[-4:] == [S.LAND, S.TOUCHDOWN, S.DISARM, S.DONE]
    assert events(outs) == []
    touchdown = [o for o in outs if o.state is S.TOUCHDOWN]
    fractions = [o.idle_fraction for o in touchdown]
    assert fractions[0] < 0.1 and fractions[-1] == 1.0
    assert all(b >= a for a, b in itertools.pairwise(fractions))
    assert all(o.command_mode is CommandMode.IDLE for o in touchdown)
    # the FCU's detector needs 1 s at idle: touchdown waits for it, then one disarm
    at_idle = next(o.t_s for o in touchdown if o.idle_fraction >= 1.0)
    assert first(outs, S.DISARM).t_s - at_idle >= 1.0 - DT_S
    assert sum(o.request_disarm for o in outs) == 1 and not world.armed


def test_fcu_velocity_noise_on_the_ground_does_not_hold_up_touchdown() -> None:
    # PX4's velocity estimate on the ground: 0.1-0.27 m/s of noise; mocap is still
    rng = np.random.default_rng(3)

    def noisy(world: World, out: MissionOutput) -> None:
        if out.state in (S.LAND, S.TOUCHDOWN, S.DISARM):
            world.v_ned = world.v_ned + rng.normal(0.0, 0.15, 3)

    outs, _ = fly(HOVER, hooks=[noisy])
    assert states(outs)[-4:] == [S.LAND, S.TOUCHDOWN, S.DISARM, S.DONE]
    assert events(outs) == []


def test_an_fcu_that_never_reports_landed_gets_the_landing() -> None:
    outs, _ = fly(HOVER, World(land_detect_s=1e9))
    assert states(outs)[-4:] == [S.LAND, S.TOUCHDOWN, S.FCU_LAND, S.DONE]
    assert events(outs) == [F.FCU_NOT_LANDED]
    assert not any(o.request_disarm for o in outs)


def test_an_fcu_that_lands_in_its_own_mode_gets_the_vehicle_on_the_ground() -> None:
    outs, world = fly(HOVER, World(land_mode_on_ground=True))
    assert events(outs) == []  # leaving offboard for its land mode is no failsafe
    assert states(outs)[-3:] == [S.LAND, S.TOUCHDOWN, S.DONE]
    handover = next(o for o in outs if o.request_land_fcu)
    assert handover.state is S.TOUCHDOWN and handover.idle_fraction == 1.0
    after = [o for o in outs if o.t_s > handover.t_s and not o.done]
    assert all(o.command_mode is CommandMode.NONE for o in after)
    assert not world.armed



# --- the take-off's lift-off and ground contact in flight ------------------------------


@pytest.mark.parametrize("hover_ratio", [0.8, 1.2])
def test_take_off_ramps_the_thrust_until_mocap_sees_the_lift_off(hover_ratio: float) -> None:
    outs, world = fly(HOVER, World(hover_ratio=hover_ratio))
    assert outs[-1].done and outs[-1].failsafe is None and not world.armed
    takeoff = [o for o in outs if o.state is S.TAKEOFF]
    modes = [o.command_mode for o in takeoff]
    lifted = [i for i, o in enumerate(takeoff) if o.lifted_off]
    assert len(lifted) == 1  # seen once
    k = lifted[0]
    assert set(modes[:k]) == {CommandMode.LIFTOFF} and set(modes[k:]) == {CommandMode.TRACK}
    ramp_s = [o.liftoff_s for o in takeoff[:k]]
    assert ramp_s == sorted(ramp_s) and ramp_s[0] == 0.0
    tk = TakeoffConfig()
    # seen within a few steps of the ramp passing the true hover thrust, not before
    passed_s = (hover_ratio - tk.liftoff_start) / tk.liftoff_rate_s
    assert passed_s < ramp_s[-1] < passed_s + 0.5
    assert not any(o.observer_on for o in takeoff[:k])
    # the climb starts where the vehicle is and never outruns takeoff.speed_m_s
    climb = takeoff[k].reference
    assert climb is not None
    t0 = takeoff[k].t_s
    assert climb.sample(t0).p_ned[2] == pytest.approx(GROUND_Z - 0.02, abs=LIFTOFF_SPEED_M_S * DT_S)
    speeds = [abs(climb.sample(t0 + dt).v_ned[2]) for dt in np.arange(0.0, 6.0, 0.05)]
    assert tk.speed_m_s * 0.99 < max(speeds) <= tk.speed_m_s + 1e-9


def test_no_lift_off_at_the_highest_thrust_disarms_on_the_ground() -> None:
    outs, world = fly(HOVER, World(hover_ratio=2.0))  # twice the configured weight
    assert events(outs) == [FailsafeReason.LIFTOFF_NOT_SEEN]
    assert states(outs)[-3:] == [S.TAKEOFF, S.DISARM, S.DONE] and not world.armed
    assert all(o.command_mode is not CommandMode.TRACK for o in outs)
    assert world.p_ned[2] == GROUND_Z


def test_the_observer_is_off_while_the_vehicle_is_pushed_onto_the_floor_in_flight() -> None:
    down = at_state(S.HOVER, lambda w: setattr(w, "offset_ned", np.array([0.0, 0.0, 2.0])), 2.0)
    up = at_state(S.HOVER, lambda w: setattr(w, "offset_ned", np.zeros(3)), 4.0)
    outs, world = fly(HOVER, hooks=[down, up])
    assert outs[-1].done and not world.armed
    hover = [o for o in outs if o.state is S.HOVER]
    on = [o.observer_on for o in hover]
    assert on[0] and on[-1]  # on in the air
    t_off = [o.t_s for o in hover if not o.observer_on]
    start = hover[0].t_s
    # off from the push (2 s in) to the release (4 s in), to a step
    assert t_off[0] == pytest.approx(start + 2.0, abs=2 * DT_S)
    assert t_off[-1] == pytest.approx(start + 4.0, abs=2 * DT_S)
