"""The flight controller: estimator, commander, land detector and control loops wired up.

``Px4Fcu.control_step`` runs once per control period (>= 250 Hz of sim time): sample the
IMU, update the estimate, the land detector and the commander, then turn the active
setpoint (offboard attitude/rates/position, or the FCU's own hold, take-off, land and
return) into attitude -> rate -> torque and, through the quad-X mixer, into four motor
commands. Time is an argument; nothing here touches a clock or a socket.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from sitl.battery import BatteryState
from sitl.common.attitude_control import AttitudeControl, RateControl
from sitl.common.estimator import Estimator, EstimatorConfig, VisionSample
from sitl.common.fmath import Q_IDENTITY, Quat, Vec3, q_from_euler, q_normalize, q_yaw
from sitl.common.geo import Home, local_to_global
from sitl.common.mavlink import FORCE_ARM_DISARM, MavResult, mavlink
from sitl.common.mixer import mix_quad_x
from sitl.common.personality import FlightState, MotorCommands
from sitl.common.sensors import ImuSample, SensorNoise, Sensors
from sitl.px4.commander import Commander, Health, Notice
from sitl.px4.ekf2 import configure_ekf2
from sitl.px4.gains import attitude_gains, rate_gains
from sitl.px4.land_detector import LandDetector, LandDetectorParams, LandInputs, LandState
from sitl.px4.modes import NavState
from sitl.px4.params import ParamTable
from sitl.px4.position_control import PositionControl, PositionGains, PositionSetpoint

NAN = float("nan")

ATT_IGNORE_ROLL_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
ATT_IGNORE_PITCH_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
ATT_IGNORE_YAW_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
ATT_THRUST_BODY_SET: int = getattr(mavlink, "ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET", 32)
"""Use SET_ATTITUDE_TARGET's thrust_body (bit 5; newer than pymavlink 2.4.50's dialect)."""
ATT_IGNORE_THROTTLE = mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
ATT_IGNORE_ATTITUDE = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE

POS_IGNORE_X = mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
POS_IGNORE_Y = mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
POS_IGNORE_Z = mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
POS_IGNORE_VX = mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
POS_IGNORE_VY = mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
POS_IGNORE_VZ = mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
POS_IGNORE_YAW = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE


@dataclass(frozen=True)
class FcuConfig:
    """Flight-controller settings that are not PX4 parameters.

    home_*: the global position of the local frame's origin (PX4 SITL's default home),
    deg / m AMSL. takeoff_reached_m: distance to the take-off altitude counted as done.
    """

    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    takeoff_reached_m: float = 0.15
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)


@dataclass
class _Offboard:
    kind: str = "none"  # "attitude", "rates", "position"
    q_sp: Quat = Q_IDENTITY
    thrust: float = 0.0
    yaw_rate_ff: float = NAN
    rates: Vec3 = (0.0, 0.0, 0.0)
    pos: PositionSetpoint | None = None


class Px4Fcu:
    """A PX4-like multicopter flight controller (one vehicle)."""

    boot_at_s = 0.0
    """PX4 boots with the simulator: its time is sim time."""

    def __init__(
        self,
        params: ParamTable,
        rng: np.random.Generator,
        config: FcuConfig | None = None,
        start_p_ned: Vec3 = (0.0, 0.0, 0.0),
        start_yaw_rad: float = 0.0,
    ) -> None:
        self.config = c = config or FcuConfig()
        self.params = params
        # A third child leaves the first two (and so their streams) as they were.
        sensor_rng, est_rng, est_error_rng = rng.spawn(3)
        self.sensors = Sensors(sensor_rng, c.sensor_noise)
        self.estimator = Estimator(est_rng, c.estimator, origin_ned=start_p_ned,
                                   error_rng=est_error_rng)
        self.commander = Commander(params)
        self.att_ctrl = AttitudeControl()
        self.rate_ctrl = RateControl()
        self.pos_ctrl = PositionControl()
        self.land = LandDetector()
        self.apply_params()
        self.motor_cmd: MotorCommands = (0.0, 0.0, 0.0, 0.0)
        self.thrust_sp = 0.0
        self.q_sp: Quat = q_from_euler(0.0, 0.0, start_yaw_rad)
        self.w_sp: Vec3 = (0.0, 0.0, 0.0)
        self.home: Home | None = None
        self.t_s = 0.0
        self._offboard = _Offboard()
        self._last_nav: NavState | None = None
        self._hold: PositionSetpoint | None = None
        self._takeoff_z = 0.0
        self._takeoff_z_sp = 0.0
        self._rtl_phase = 0
        self._land_state = LandState(True, True, True)
        self.battery = BatteryState(16.8, 0.0, 1.0, 0.0)
        """The battery monitor's reading (the simulator sets it before each step)."""

    # -- configuration ------------------------------------------------------------------

    def apply_params(self) -> None:
        """Re-read every parameter that shapes behaviour (call after any PARAM_SET)."""
        p = self.params
        self.att_ctrl.set_gains(attitude_gains(p))
        self.rate_ctrl.set_gains(rate_gains(p))
        self.pos_ctrl.set_gains(PositionGains.from_params(p))
        self.land.params = LandDetectorParams.from_params(p)
        configure_ekf2(self.estimator, p)

    @property
    def hover_thrust(self) -> float:
        """The controller's belief of the hover thrust (MPC_THR_HOVER)."""
        return self.params.get("MPC_THR_HOVER")

    # -- health -------------------------------------------------------------------------

    def health(self) -> Health:
        """What the estimate allows now."""
        e = self.estimator
        return _HEALTH[
            e.attitude_valid,
            e.xy_valid and e.z_valid,
            e.z_valid,
            self.t_s >= e.config.position_ready_s and e.z_valid,
        ]

    @property
    def land_state(self) -> LandState:
        """The land detector's last output."""
        return self._land_state

    # -- inputs from MAVLink ------------------------------------------------------------

    def on_attitude_target(
        self,
        t_s: float,
        q: Quat,
        body_rates: Vec3,
        thrust: float,
        type_mask: int,
        thrust_body: Vec3 | None = None,
    ) -> bool:
        """SET_ATTITUDE_TARGET as PX4's receiver takes it. Returns whether it counted as an
        offboard setpoint (it does when it carries an attitude or roll and pitch rates)."""
        attitude = not type_mask & ATT_IGNORE_ATTITUDE
        rates = not type_mask & (ATT_IGNORE_ROLL_RATE | ATT_IGNORE_PITCH_RATE)
        if not (attitude or rates):
            return False
        if type_mask & ATT_THRUST_BODY_SET and thrust_body is not None:
            collective = -thrust_body[2]
        elif type_mask & ATT_IGNORE_THROTTLE:
            collective = 0.0
        else:
            collective = thrust
        collective = collective if math.isfinite(collective) else 0.0
        ob = self._offboard
        if attitude:
            qn = q_normalize(q) if all(math.isfinite(x) for x in q) else ob.q_sp
            ob.kind = "attitude"
            ob.q_sp = qn
            ob.yaw_rate_ff = NAN if type_mask & ATT_IGNORE_YAW_RATE else body_rates[2]
        else:
            ob.kind = "rates"
            ob.rates = (
                _finite_or_zero(body_rates[0]),
                _finite_or_zero(body_rates[1]),
                0.0 if type_mask & ATT_IGNORE_YAW_RATE else _finite_or_zero(body_rates[2]),
            )
        ob.thrust = min(max(collective, 0.0), 1.0)
        self.commander.on_offboard_setpoint(t_s)
        return True

    def on_position_target(
        self, t_s: float, p_ned: Vec3, v_ned: Vec3, yaw_rad: float, type_mask: int
    ) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED (frame LOCAL_NED): position and/or velocity."""
        px = NAN if type_mask & POS_IGNORE_X else p_ned[0]
        py = NAN if type_mask & POS_IGNORE_Y else p_ned[1]
        pz = NAN if type_mask & POS_IGNORE_Z else p_ned[2]
        vx = 0.0 if type_mask & POS_IGNORE_VX else _finite_or_zero(v_ned[0])
        vy = 0.0 if type_mask & POS_IGNORE_VY else _finite_or_zero(v_ned[1])
        vz = 0.0 if type_mask & POS_IGNORE_VZ else _finite_or_zero(v_ned[2])
        yaw = q_yaw(self.estimator.q_ned_frd) if type_mask & POS_IGNORE_YAW else yaw_rad
        if not math.isfinite(yaw):
            yaw = q_yaw(self.estimator.q_ned_frd)
        ob = self._offboard
        ob.kind = "position"
        ob.pos = PositionSetpoint((px, py, pz), (vx, vy, vz), yaw)
        self.commander.on_offboard_setpoint(t_s)
        return True

    def on_vision(self, sample: VisionSample) -> None:
        """External vision for the estimator."""
        self.estimator.on_vision(sample)

    # -- commands -----------------------------------------------------------------------

    def arm(self, t_s: float, arm: bool, param2: float) -> MavResult:
        """MAV_CMD_COMPONENT_ARM_DISARM."""
        forced = abs(param2 - FORCE_ARM_DISARM) < 0.5
        if arm:
            result = self.commander.request_arm(t_s, self.health(), forced)
            if result is MavResult.ACCEPTED:
                self.land.reset_landed(t_s)
                self._set_home()
                self._last_nav = None
            return result
        # Commander::disarm accepts maybe_landed as well as landed.
        ls = self._land_state
        return self.commander.request_disarm(t_s, ls.landed or ls.maybe_landed, forced)

    def set_mode(self, t_s: float, nav: NavState) -> MavResult:
        """A mode switch."""
        return self.commander.request_mode(nav, t_s, self.health())

    def takeoff(self, t_s: float, alt_amsl_m: float) -> MavResult:
        """MAV_CMD_NAV_TAKEOFF: climb to ``alt_amsl_m`` (NaN: MIS_TAKEOFF_ALT above home)."""
        res = self.commander.request_mode(NavState.AUTO_TAKEOFF, t_s, self.health())
        if res is MavResult.ACCEPTED:
            home_z = self.home.p_ned[2] if self.home else self.estimator.p_ned[2]
            if math.isfinite(alt_amsl_m) and self.home is not None:
                height = alt_amsl_m - self.home.alt_m
            else:
                height = self.params.get("MIS_TAKEOFF_ALT")
            self._takeoff_z = home_z - max(height, 0.5)
            self._last_nav = None
        return res

    # -- the loop -----------------------------------------------------------------------

    def control_step(
        self,
        t_s: float,
        dt_s: float,
        p_ned: Vec3,
        v_ned: Vec3,
        q_ned_frd: Quat,
        w_frd: Vec3,
        specific_force_frd: Vec3,
        on_ground: bool = False,
    ) -> MotorCommands:
        """One control period at ``t_s`` given the truth (``on_ground``: the vehicle
        rests on the floor or a surface); returns the motor commands."""
        self.t_s = t_s
        imu = self.sensors.sample_imu(t_s, specific_force_frd, w_frd)
        est = self.estimator
        # The velocity noise seen on a real PX4 at rest: on the floor with the land
        # detector saying landed (its state of the step before), not a grasp's fingertips
        # touching an object in flight, which is contact too.
        resting = on_ground and self._land_state.landed
        est.update(t_s, dt_s, p_ned, v_ned, q_ned_frd, imu, self.sensors.gyro_bias_frd,
                   resting)
        health = self.health()
        if self.home is None and health.local_position_valid:
            self._set_home()
        cmdr = self.commander
        nav = cmdr.nav_state
        climb_ctl = nav is not NavState.OFFBOARD or self._offboard.kind == "position"
        climb_ctl = climb_ctl and nav not in (NavState.STABILIZED, NavState.ACRO)
        self._land_state = self.land.update(t_s, cmdr.armed, LandInputs(
            self.thrust_sp, est.v_ned, est.w_frd, climb_ctl, imu.accel_frd,
            self.pos_ctrl.vz_sp_ned,
        ))
        cmdr.update(t_s, health, self._land_state.landed, self.battery.remaining)
        nav = cmdr.nav_state
        if nav is not self._last_nav:
            self._enter(nav)
            self._last_nav = nav

        if not cmdr.armed or cmdr.terminated:
            self.rate_ctrl.reset_integral()
            self.pos_ctrl.reset()
            self.thrust_sp = 0.0
            self.w_sp = (0.0, 0.0, 0.0)
            self.motor_cmd = (0.0, 0.0, 0.0, 0.0)
            return self.motor_cmd

        q_sp, thrust, rates = self._setpoint(nav, dt_s)
        if rates is None:
            w_sp = self.att_ctrl.update(est.q_ned_frd, q_sp, self._yaw_ff(nav))
            self.q_sp = q_sp
        else:
            w_sp = rates
        self.w_sp = w_sp
        self.thrust_sp = thrust
        torque = self.rate_ctrl.update(w_sp, est.w_frd, dt_s, self._land_state.maybe_landed)
        self.motor_cmd = mix_quad_x(thrust, torque, raise_thrust=False)
        return self.motor_cmd

    # -- internals ----------------------------------------------------------------------

    def _yaw_ff(self, nav: NavState) -> float:
        if nav is NavState.OFFBOARD and self._offboard.kind == "attitude":
            return self._offboard.yaw_rate_ff
        return NAN

    def _set_home(self) -> None:
        e = self.estimator
        if not (e.xy_valid and e.z_valid):
            return
        p = e.p_ned
        self.home = Home(p, q_yaw(e.q_ned_frd), *self.local_to_global(p))

    def local_to_global(self, p_ned: Vec3) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m AMSL) of a local position (flat earth at the origin)."""
        c = self.config
        return local_to_global(c.home_lat_deg, c.home_lon_deg, c.home_alt_m, p_ned)

    def _enter(self, nav: NavState) -> None:
        e = self.estimator
        yaw = q_yaw(e.q_ned_frd)
        self._hold = PositionSetpoint(e.p_ned, (0.0, 0.0, 0.0), yaw)
        if nav is NavState.AUTO_TAKEOFF:
            self._takeoff_z_sp = e.p_ned[2]
        if nav is NavState.AUTO_RTL:
            self._rtl_phase = 0
        if nav is not NavState.OFFBOARD:
            self.pos_ctrl.reset()

    def _setpoint(self, nav: NavState, dt_s: float) -> tuple[Quat, float, Vec3 | None]:
        e = self.estimator
        ob = self._offboard
        hold = self._hold or PositionSetpoint(e.p_ned, (0.0, 0.0, 0.0), q_yaw(e.q_ned_frd))
        landed = self._land_state.landed
        if nav is NavState.OFFBOARD:
            if ob.kind == "attitude":
                return ob.q_sp, ob.thrust, None
            if ob.kind == "rates":
                return Q_IDENTITY, ob.thrust, ob.rates
            if ob.kind == "position" and ob.pos is not None:
                return self._pos(ob.pos, dt_s)
            return q_from_euler(0.0, 0.0, hold.yaw_rad), 0.0, None
        if nav is NavState.STABILIZED or nav is NavState.ACRO or nav is NavState.MANUAL:
            return q_from_euler(0.0, 0.0, hold.yaw_rad), self.hover_thrust, None
        if nav is NavState.ALTCTL:
            sp = PositionSetpoint((NAN, NAN, hold.p_ned[2]), (0.0, 0.0, 0.0), hold.yaw_rad)
            return self._pos(sp, dt_s, idle_if_landed=True)
        if nav is NavState.AUTO_TAKEOFF:
            tko = self.params.get("MPC_TKO_SPEED")
            self._takeoff_z_sp = max(self._takeoff_z, self._takeoff_z_sp - tko * dt_s)
            if abs(e.p_ned[2] - self._takeoff_z) < self.config.takeoff_reached_m:
                self.commander.takeoff_done()
            sp = PositionSetpoint(
                (hold.p_ned[0], hold.p_ned[1], self._takeoff_z_sp), (0.0, 0.0, -tko * 0.5),
                hold.yaw_rad,
            )
            return self._pos(sp, dt_s)
        if nav is NavState.AUTO_LAND:
            return self._land(hold, dt_s)
        if nav is NavState.AUTO_RTL:
            return self._rtl(hold, dt_s)
        # POSCTL, AUTO_LOITER, AUTO_MISSION: hold where the mode started.
        if landed and hold.p_ned[2] > e.p_ned[2] - 0.3:
            return q_from_euler(0.0, 0.0, hold.yaw_rad), 0.0, None
        return self._pos(hold, dt_s)

    def _land(self, hold: PositionSetpoint, dt_s: float) -> tuple[Quat, float, Vec3 | None]:
        if self._land_state.landed:
            return q_from_euler(0.0, 0.0, hold.yaw_rad), 0.0, None
        speed = self.params.get("MPC_LAND_SPEED")
        sp = PositionSetpoint((hold.p_ned[0], hold.p_ned[1], NAN), (0.0, 0.0, speed),
                              hold.yaw_rad)
        return self._pos(sp, dt_s)

    def _rtl(self, hold: PositionSetpoint, dt_s: float) -> tuple[Quat, float, Vec3 | None]:
        e = self.estimator
        home = self.home
        if home is None:
            return self._land(hold, dt_s)
        # Return at the altitude of the mode start, at least 1 m above home.
        z_ret = min(hold.p_ned[2], home.p_ned[2] - 1.0)
        if self._rtl_phase == 0:
            if abs(e.p_ned[2] - z_ret) < 0.2:
                self._rtl_phase = 1
            return self._pos(PositionSetpoint((hold.p_ned[0], hold.p_ned[1], z_ret),
                                              (0.0, 0.0, 0.0), hold.yaw_rad), dt_s)
        if self._rtl_phase == 1:
            d = math.hypot(e.p_ned[0] - home.p_ned[0], e.p_ned[1] - home.p_ned[1])
            if d < 0.2:
                self._rtl_phase = 2
                self._hold = PositionSetpoint((home.p_ned[0], home.p_ned[1], z_ret),
                                              (0.0, 0.0, 0.0), hold.yaw_rad)
            return self._pos(PositionSetpoint((home.p_ned[0], home.p_ned[1], z_ret),
                                              (0.0, 0.0, 0.0), hold.yaw_rad), dt_s)
        return self._land(self._hold or hold, dt_s)

    def _pos(
        self, sp: PositionSetpoint, dt_s: float, idle_if_landed: bool = False
    ) -> tuple[Quat, float, Vec3 | None]:
        e = self.estimator
        if idle_if_landed and self._land_state.landed and not sp.p_ned[2] < e.p_ned[2] - 0.3:
            return q_from_euler(0.0, 0.0, sp.yaw_rad), 0.0, None
        q_sp, thrust = self.pos_ctrl.update(e.p_ned, e.v_ned, sp, dt_s)
        return q_sp, thrust, None

    # -- for telemetry ------------------------------------------------------------------

    @property
    def imu(self) -> ImuSample:
        """The newest IMU sample."""
        return self.sensors.last_imu

    @property
    def estimate(self) -> Estimator:
        """The state estimate the telemetry reports."""
        return self.estimator

    @property
    def notices(self) -> Sequence[Notice]:
        """The commander's notices not yet sent."""
        return self.commander.notices

    def drain_notices(self) -> list[tuple[int, str]]:
        """Take the commander's notices as STATUSTEXTs (severity, text)."""
        return [(n.severity, n.reason.value) for n in self.commander.drain_notices()]

    def flight_state(self) -> FlightState:
        """Mode (PX4's name), armed, in a failsafe."""
        c = self.commander
        return FlightState(c.nav_state.value, c.armed, c.failsafe)


_HEALTH = {
    (att, pos, alt, ready): Health(
        attitude_valid=att, local_position_valid=pos, local_altitude_valid=alt,
        estimator_ready=ready,
    )
    for att in (False, True) for pos in (False, True) for alt in (False, True)
    for ready in (False, True)
}
"""Every possible health, built once: it is asked for at the control rate."""


def _finite_or_zero(x: float) -> float:
    return x if math.isfinite(x) else 0.0
