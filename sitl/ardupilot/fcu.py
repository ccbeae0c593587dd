"""The ArduCopter flight controller: sensors, EKF3, modes (``flight``), arming, land
detector, failsafes, position and attitude control and the motor output stage wired up.

``ArduCopterFcu.control_step`` runs once per control period with the simulator's time
and the plant's truth and returns the four plant commands. The FCU keeps its own boot
time (``Copter.t_boot_s``): it boots when the simulator starts it (on the first client,
like ArduPilot SITL) and again on MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN; parameters survive
a reboot, everything else starts over. Commands return MAVLink results; what ArduCopter
would say goes to ``notices`` (severity, text) and parameter announcements to
``param_notices``. Nothing here touches a socket or a clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sitl.ardupilot.arming import (
    FORCE_ARM_MAGIC,
    ArmRefusal,
    ArmState,
    BootTimeline,
    arm_refusal,
)
from sitl.ardupilot.attitude import ApAttitudeControl, AttitudeSettings
from sitl.ardupilot.copter import Copter
from sitl.ardupilot.ekf import ApEkf, GlobalOrigin, ardupilot_estimator_config
from sitl.ardupilot.flight import FlightModes, GuidedSub
from sitl.ardupilot.guided import Rejection, interpret_attitude_target
from sitl.ardupilot.land_detector import CopterLandDetector
from sitl.ardupilot.modes import CopterMode, mode_of
from sitl.ardupilot.motors import DesiredSpool, EscModel, MotorParams, Motors, SpoolState
from sitl.ardupilot.params import ApParamTable
from sitl.ardupilot.position_control import (
    GRAVITY_M_S2,
    XyController,
    XyGains,
    ZController,
    ZGains,
)
from sitl.battery import BatteryState
from sitl.common.estimator import Estimator, EstimatorConfig, VisionSample
from sitl.common.fmath import (
    Quat,
    Vec3,
    clamp,
    q_dcm_z,
    q_from_euler,
    q_rotate,
    q_to_euler,
    q_yaw,
)
from sitl.common.geo import Home, global_to_local, local_to_global
from sitl.common.mavlink import FORCE_ARM_DISARM, MavResult, Severity
from sitl.common.personality import FlightState, MotorCommands
from sitl.common.sensors import ImuSample, SensorNoise, Sensors

ARMING_DELAY_S = 2.0
"""After arming the motors stay stopped this long (ArduCopter's ARMING_DELAY_SEC)."""
HOVER_LEARN_TC_S = 10.0
HOVER_MIN, HOVER_MAX = 0.125, 0.6875
FLT_EPSILON = 1.1920929e-07
"""ArduPilot's is_zero(): |x| < FLT_EPSILON (AP_Math.h)."""
EKF_FAILSAFE_S = 1.0
LAND_PAUSE_S = 4.0
NOT_ARMABLE = frozenset({CopterMode.LAND, CopterMode.RTL, CopterMode.BRAKE, CopterMode.AUTO})
"""Modes ArduCopter will not arm in (their allows_arming(); AUTO with AUTO_OPTIONS 0)."""
_GYRO_CAL_S = 1.0
"""When the boot-time gyro calibration finishes (its offsets are announced)."""
GROUND_ALT_AMSL_M = 10.0
"""Altitude of the ground the barometer is calibrated at (m AMSL); what ArduCopter
reports as its altitude above sea level is relative to it."""


@dataclass(frozen=True)
class ApFcuConfig:
    """Settings of the simulated ArduCopter that are not parameters: boot timeline,
    sensor errors, the ESCs (the world's), the estimate model, home used when a client
    sets none."""

    timeline: BootTimeline = field(default_factory=BootTimeline)
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
    esc: EscModel = field(default_factory=EscModel)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)


@dataclass
class _Failsafes:
    ekf: bool = False
    battery_low: bool = False
    battery_critical: bool = False
    gcs: bool = False

    @property
    def any(self) -> bool:
        return self.ekf or self.battery_low or self.battery_critical or self.gcs


class ArduCopterFcu:
    """One ArduCopter."""

    def __init__(
        self,
        params: ApParamTable,
        rng: np.random.Generator,
        config: ApFcuConfig | None = None,
        start_p_ned: Vec3 = (0.0, 0.0, 0.0),
        start_yaw_rad: float = 0.0,
    ) -> None:
        self.config = config or ApFcuConfig()
        self.params = params
        self._rng = rng
        self._start_p = start_p_ned
        self._start_yaw = start_yaw_rad
        self.boots = 0
        self.battery = BatteryState(16.8, 0.0, 1.0, 0.0)
        """The battery monitor's reading (the simulator sets it before each step)."""
        self.notices: list[tuple[int, str]] = []
        self.param_notices: list[str] = []
        self._boot(0.0)

    # -- boot ---------------------------------------------------------------------------

    def _boot(self, t_s: float) -> None:
        c = self.config
        self.params.reboot()
        sensor_rng, est_rng, cal_rng = self._rng.spawn(3)
        self.boot_at_s = t_s
        self.sensors = Sensors(sensor_rng, c.sensor_noise)
        self.ekf = ApEkf(est_rng, ardupilot_estimator_config(c.estimator), self._start_p)
        self._cal_rng = cal_rng
        self.motors = Motors(MotorParams.from_params(self.params), c.esc)
        self.att = ApAttitudeControl()
        self.zc = ZController()
        self.xyc = XyController()
        self.land = CopterLandDetector()
        self.copter = Copter(self.params, self.ekf, self.att, self.zc, self.xyc, self.motors,
                             self.land)
        self.modes = FlightModes(self.copter, self._start_yaw)
        self.in_arming_delay = False
        self.arm_time_s = 0.0
        self.ready = False
        self.failsafe = _Failsafes()
        self._disarm_since: float | None = None
        self._pos_lost_since: float | None = None
        self._batt_low_since: float | None = None
        self._batt_crt_since: float | None = None
        self._gcs_last_s: float | None = None
        self._prearm_report_s = self.config.timeline.prearm_report_period_s
        self._events_done: set[str] = set()
        self._gyro_filt: Vec3 = (0.0, 0.0, 0.0)
        self._accel_filt: Vec3 = (0.0, 0.0, -GRAVITY_M_S2)
        self.imu_published = ImuSample(0.0, (0.0, 0.0, -GRAVITY_M_S2), (0.0, 0.0, 0.0))
        self.gyro_offsets: Vec3 = (0.0, 0.0, 0.0)
        self.motor_cmd: MotorCommands = (0.0, 0.0, 0.0, 0.0)
        self._last_location: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.att.reset(q_from_euler(0.0, 0.0, self._start_yaw))
        self.apply_params()
        self.boots += 1

    def reboot(self, t_s: float) -> MavResult:
        """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN (param1 1): refused while armed."""
        if self.copter.armed:
            return MavResult.FAILED
        self._boot(t_s)
        return MavResult.ACCEPTED

    def apply_params(self) -> None:
        """Re-read every parameter that shapes behaviour (after any PARAM_SET)."""
        p = self.params
        self.motors.params = MotorParams.from_params(p)
        self.att.set_settings(AttitudeSettings.from_params(p))
        self.zc.gains = ZGains.from_params(p)
        self.xyc.gains = XyGains.from_params(p)
        self.ekf.configure(p)

    # -- facts for the face -------------------------------------------------------------

    @property
    def mode(self) -> CopterMode:
        """The flight mode in force."""
        return self.copter.mode

    @property
    def armed(self) -> bool:
        """Whether the motors are armed."""
        return self.copter.armed

    @property
    def home(self) -> Home | None:
        """Home, once set."""
        return self.copter.home

    @property
    def throttle_in(self) -> float:
        """The throttle asked of the motors before angle boost, 0..1."""
        return self.copter.throttle_in

    @property
    def estimate(self) -> Estimator:
        """The state estimate the telemetry reports (EKF3's outputs)."""
        return self.ekf.est

    @property
    def hover_throttle(self) -> float:
        """MOT_THST_HOVER: the belief the altitude controller uses (learnt in flight)."""
        return self.copter.hover_throttle

    @property
    def land_complete(self) -> bool:
        """ArduCopter's ap.land_complete."""
        return self.land.land_complete

    @property
    def taking_off(self) -> bool:
        """In GUIDED's take-off."""
        return self.modes.taking_off

    @property
    def position_control_active(self) -> bool:
        """The horizontal position controller runs (HEARTBEAT's GUIDED_ENABLED bit)."""
        return self.modes.position_control_active

    @property
    def pos_target_ned(self) -> Vec3 | None:
        """GUIDED's position target (NED m from the EKF origin); None while GUIDED flies
        no position (angle control) or another mode runs."""
        if not self.copter.mode.is_guided or self.modes.guided_sub is GuidedSub.ANGLE:
            return None
        return self.modes.pos_target

    @property
    def landing(self) -> bool:
        """In LAND, or RTL's final descent."""
        return self.modes.landing

    def local_to_global(self, p_ned: Vec3) -> tuple[float, float, float] | None:
        """(lat deg, lon deg, alt m AMSL) of a local position, None without an origin."""
        o = self.ekf.origin
        if o is None:
            return None
        return local_to_global(o.lat_deg, o.lon_deg, o.alt_m, p_ned)

    def location(self) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m AMSL) of the vehicle, the last known one when there
        is none now (ArduPilot sends stale values rather than nothing)."""
        if self.ekf.position_ok:
            g = self.local_to_global(self.ekf.est.p_ned)
            if g is not None:
                self._last_location = g
        return self._last_location

    def flight_state(self) -> FlightState:
        """Mode (ArduCopter's name), armed, in a failsafe."""
        return FlightState(self.copter.mode.label, self.copter.armed, self.failsafe.any)

    def prearm_ok(self) -> bool:
        """Whether the pre-arm checks pass now (SYS_STATUS's PREARM_CHECK bit)."""
        return self.copter.armed or self._arm_refusal(False) is None

    # -- commands -----------------------------------------------------------------------

    def set_mode(self, number: int) -> MavResult:
        """A mode change by number (DO_SET_MODE, SET_MODE, NAV_LAND...)."""
        mode = mode_of(number)
        if mode is None:
            self._say(Severity.WARNING, f"No such mode {int(number)}")
            return MavResult.FAILED
        if mode is self.copter.mode:
            return MavResult.ACCEPTED
        if self.copter.armed:
            if mode.requires_position and not self.ekf.position_ok:
                self._say(Severity.WARNING, f"Mode change to {mode.label} failed: "
                          "requires position")
                return MavResult.FAILED
            if (not self.ekf.altitude_ok and self.copter.mode.has_manual_throttle
                    and not mode.has_manual_throttle):
                self._say(Severity.WARNING, f"Mode change to {mode.label} failed: "
                          "need alt estimate")
                return MavResult.FAILED
            if mode is CopterMode.AUTO:
                self._say(Severity.WARNING, "Mode change to AUTO failed: init failed")
                return MavResult.FAILED
        self.modes.enter(mode)
        return MavResult.ACCEPTED

    def arm(self, param1: float, param2: float) -> MavResult:
        """MAV_CMD_COMPONENT_ARM_DISARM: param1 1 arm, 0 disarm; param2 2989 / 21196
        force."""
        if param1 == 1.0:
            if self.copter.armed:
                return MavResult.ACCEPTED
            forced = abs(param2 - FORCE_ARM_MAGIC) < 0.5
            why = self._arm_refusal(forced)
            if why is not None:
                self._say(Severity.CRITICAL, why.value)
                return MavResult.FAILED
            if not forced and self.copter.mode in NOT_ARMABLE:
                self._say(Severity.CRITICAL, f"Arm: {self.copter.mode.label} mode not armable")
                return MavResult.FAILED
            self._do_arm()
            return MavResult.ACCEPTED
        if param1 == 0.0:
            if not self.copter.armed:
                return MavResult.ACCEPTED
            if abs(param2 - FORCE_ARM_DISARM) >= 0.5 and not self.land.land_complete:
                return MavResult.FAILED
            self.disarm()
            return MavResult.ACCEPTED
        return MavResult.UNSUPPORTED

    def takeoff(self, alt_m: float) -> MavResult:
        """MAV_CMD_NAV_TAKEOFF: climb ``alt_m`` above home (GUIDED only, armed, landed;
        GUIDED_NOGPS takes off with positive thrust instead)."""
        c = self.copter
        if not c.armed or not self.land.land_complete or c.mode is not CopterMode.GUIDED:
            return MavResult.FAILED
        if not math.isfinite(alt_m) or alt_m <= 0.0:
            return MavResult.FAILED
        home_z = c.home.p_ned[2] if c.home is not None else self.ekf.est.p_ned[2]
        self.modes.start_takeoff(home_z - alt_m)
        c.auto_armed = True
        return MavResult.ACCEPTED

    def set_origin(self, lat_deg: float, lon_deg: float, alt_m: float) -> bool:
        """SET_GPS_GLOBAL_ORIGIN: once set it stays (EKF3 refuses a second origin)."""
        if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
            return False
        if self.ekf.origin is not None:
            return True
        self.ekf.origin = GlobalOrigin(lat_deg, lon_deg, alt_m)
        self._say(Severity.INFO, "EKF3 IMU0 origin set")
        self._say(Severity.INFO, "EKF3 IMU1 origin set")
        return True

    def set_home(self, use_current: bool, lat_deg: float, lon_deg: float,
                 alt_m: float) -> MavResult:
        """MAV_CMD_DO_SET_HOME: needs the EKF origin."""
        if self.ekf.origin is None:
            return MavResult.FAILED
        e = self.ekf.est
        if use_current:
            if not self.ekf.position_ok:
                return MavResult.FAILED
            self._set_home_here()
            return MavResult.ACCEPTED
        o = self.ekf.origin
        p_ned = global_to_local(o.lat_deg, o.lon_deg, o.alt_m, lat_deg, lon_deg, alt_m)
        self.copter.home = Home(p_ned, q_yaw(e.q_ned_frd), lat_deg, lon_deg, alt_m)
        return MavResult.ACCEPTED

    def on_attitude_target(self, t_s: float, q: Quat, rates: Vec3, thrust: float,
                           type_mask: int) -> Rejection | None:
        """SET_ATTITUDE_TARGET (the caller checked the target ids)."""
        if not self.copter.mode.is_guided:
            return Rejection.NOT_GUIDED
        p = self.params
        cmd = interpret_attitude_target(
            q, rates, thrust, type_mask, p.get_int("GUID_OPTIONS"),
            p.get("WPNAV_SPEED_UP") * 0.01, p.get("WPNAV_SPEED_DN") * 0.01,
        )
        if isinstance(cmd, Rejection):
            if cmd is not Rejection.NON_UNIT_QUATERNION and self.copter.mode is CopterMode.GUIDED:
                self.modes.guided_hold()
            return cmd
        self.modes.take_angle_target(cmd, self._now(t_s))
        return None

    def on_position_target(self, t_s: float, p_ned: Vec3 | None, v_ned: Vec3 | None) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED in GUIDED: a position (with a velocity feed-
        forward) or a velocity alone; False if not taken."""
        if self.copter.mode is not CopterMode.GUIDED:
            return False
        return self.modes.take_position_target(p_ned, v_ned, self._now(t_s))

    def on_vision(self, sample: VisionSample, quality: int = 0) -> bool:
        """External navigation (VISION_POSITION_ESTIMATE, ODOMETRY, ATT_POS_MOCAP)."""
        return self.ekf.on_vision(sample, quality)

    def on_gcs_heartbeat(self, t_s: float) -> None:
        """A HEARTBEAT from MAV_GCS_SYSID (the GCS failsafe's proof of life)."""
        self._gcs_last_s = self._now(t_s)

    def drain_notices(self) -> list[tuple[int, str]]:
        """Take the STATUSTEXTs queued since the last call."""
        out, self.notices = self.notices, []
        return out

    def drain_param_notices(self) -> list[str]:
        """Take the names of parameters ArduCopter announced on its own."""
        out, self.param_notices = self.param_notices, []
        return out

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
        """One control period at sim time ``t_s`` given the truth (``on_ground``: the
        vehicle rests on the floor or a surface); the plant's commands."""
        c = self.copter
        tb = self._now(t_s)
        c.t_boot_s = tb
        raw = self.sensors.sample_imu(tb, specific_force_frd, w_frd)
        self.ekf.update(tb, dt_s, p_ned, v_ned, q_ned_frd, raw, self.sensors.gyro_bias_frd,
                        on_ground)
        self._imu_filters(dt_s, raw)
        self._timeline(tb)
        e = self.ekf.est
        if c.home is None and self.ekf.position_ok:
            self._set_home_here()
        if self.in_arming_delay and tb - self.arm_time_s >= ARMING_DELAY_S:
            self.in_arming_delay = False
        m = self.motors
        m.armed = c.armed
        m.interlock = c.armed and not self.in_arming_delay
        q_target = self.att.q_target
        roll_t, pitch_t, _ = q_to_euler(q_target)
        # get_att_error_angle_deg: the angle between the thrust vectors (yaw left out)
        z_t, z_e = q_dcm_z(q_target), q_dcm_z(e.q_ned_frd)
        cos_err = z_t[0] * z_e[0] + z_t[1] * z_e[1] + z_t[2] * z_e[2]
        self.land.update(
            dt_s, c.armed, m.throttle, c.hover_throttle, m.limit_lower,
            self.modes.descent_wanted(), c.a_ned, e.v_ned[2], self.modes.landing,
            math.hypot(roll_t, pitch_t), math.acos(clamp(cos_err, -1.0, 1.0)),
        )
        self._auto_disarm(tb)
        self._failsafes(tb)
        m.desired = DesiredSpool.GROUND_IDLE if c.armed else DesiredSpool.SHUT_DOWN
        if self.modes.run(tb, dt_s):
            self.disarm()
        landed = self.land.land_complete or m.spool is not SpoolState.THROTTLE_UNLIMITED
        torque = self.att.update(e.q_ned_frd, self._gyro_filt, dt_s, landed)
        m.output(dt_s, torque, self.battery.voltage_v)
        self._hover_learn(dt_s)
        self.motor_cmd = m.plant_commands()
        return self.motor_cmd

    # -- internals: time, texts ---------------------------------------------------------

    def _now(self, t_s: float) -> float:
        return t_s - self.boot_at_s

    def _say(self, severity: Severity, text: str) -> None:
        self.notices.append((int(severity), text))

    def _timeline(self, tb: float) -> None:
        tl = self.config.timeline
        done = self._events_done
        if "gyro" not in done and tb >= _GYRO_CAL_S:
            done.add("gyro")
            self._gyro_calibrated()
        if "ready" not in done and tb >= tl.ready_s:
            done.add("ready")
            self.ready = True
            self._say(Severity.INFO, "ArduPilot Ready")
        if "ekf" not in done and tb >= tl.ekf_start_s:
            done.add("ekf")
            self._say(Severity.INFO, "AHRS: EKF3 active")
            self._say(Severity.INFO, "EKF3 IMU0 initialised")
            self._say(Severity.INFO, "EKF3 IMU1 initialised")
        if "tilt" not in done and tb >= tl.tilt_align_s:
            done.add("tilt")
            self._say(Severity.INFO, "EKF3 IMU0 tilt alignment complete")
            self._say(Severity.INFO, "EKF3 IMU1 tilt alignment complete")
        if "extnav" not in done and self.ekf.using_extnav:
            done.add("extnav")
            self._say(Severity.INFO, "EKF3 IMU0 is using external nav data")
            self._say(Severity.INFO, "EKF3 IMU1 is using external nav data")
        if not self.copter.armed and tb >= self._prearm_report_s:
            self._prearm_report_s = tb + tl.prearm_report_period_s
            why = self._arm_refusal(False)
            if why is not None:
                self._say(Severity.CRITICAL, why.value)

    def _gyro_calibrated(self) -> None:
        """The boot-time gyro calibration: offsets near the true biases, saved (and so
        announced), with the other boot-time parameter saves."""
        p = self.params
        b = self.sensors.gyro_bias_frd
        n = self._cal_rng.standard_normal(9) * 2e-4
        for k, prefix in enumerate(("INS_GYROFFS", "INS_GYR2OFFS", "INS_GYR3OFFS")):
            for j, axis in enumerate("XYZ"):
                p.set(f"{prefix}_{axis}", b[j] + float(n[3 * k + j]))
        self.gyro_offsets = (p.get("INS_GYROFFS_X"), p.get("INS_GYROFFS_Y"),
                             p.get("INS_GYROFFS_Z"))
        for i in (1, 2, 3):
            p.set(f"INS_GYR{i}_CALTEMP", 45.0 + 0.1 * i)
        p.set("STAT_BOOTCNT", p.get("STAT_BOOTCNT") + 1)
        press = 101325.0 * (1.0 - 2.25577e-5 * GROUND_ALT_AMSL_M) ** 5.25588
        p.set("BARO1_GND_PRESS", press)
        p.set("BARO2_GND_PRESS", press + 0.5)
        self.param_notices.extend((
            "STAT_BOOTCNT",
            "INS_GYROFFS_X", "INS_GYROFFS_Y", "INS_GYROFFS_Z",
            "INS_GYR2OFFS_X", "INS_GYR2OFFS_Y", "INS_GYR2OFFS_Z",
            "INS_GYR3OFFS_X", "INS_GYR3OFFS_Y", "INS_GYR3OFFS_Z",
            "INS_GYR1_CALTEMP", "INS_GYR2_CALTEMP", "INS_GYR3_CALTEMP",
            "INS_ACC_ID", "INS_ACC2_ID", "INS_GYR_ID", "INS_GYR2_ID",
            "BARO1_GND_PRESS", "BARO2_GND_PRESS", "STAT_RUNTIME",
        ))

    def _imu_filters(self, dt_s: float, raw: ImuSample) -> None:
        p = self.params
        e = self.ekf.est
        gf, af = p.get("INS_GYRO_FILTER"), p.get("INS_ACCEL_FILTER")
        kg = _lpf_gain(gf, dt_s)
        ka = _lpf_gain(af, dt_s)
        w = e.w_frd
        g0 = self._gyro_filt
        self._gyro_filt = (g0[0] + (w[0] - g0[0]) * kg, g0[1] + (w[1] - g0[1]) * kg,
                           g0[2] + (w[2] - g0[2]) * kg)
        a = raw.accel_frd
        a0 = self._accel_filt
        self._accel_filt = (a0[0] + (a[0] - a0[0]) * ka, a0[1] + (a[1] - a0[1]) * ka,
                            a0[2] + (a[2] - a0[2]) * ka)
        off = self.gyro_offsets
        gr = raw.gyro_frd
        self.imu_published = ImuSample(
            raw.t_s, self._accel_filt, (gr[0] - off[0], gr[1] - off[1], gr[2] - off[2]))
        ab, _ = self.sensors.bias_estimates(raw.t_s)
        af_c = (self._accel_filt[0] - ab[0], self._accel_filt[1] - ab[1],
                self._accel_filt[2] - ab[2])
        f_ned = q_rotate(e.q_ned_frd, af_c)
        self.copter.a_ned = (f_ned[0], f_ned[1], f_ned[2] + GRAVITY_M_S2)

    # -- internals: arming --------------------------------------------------------------

    def _arm_refusal(self, forced: bool) -> ArmRefusal | None:
        p = self.params
        r, pt, _ = q_to_euler(self.ekf.est.q_ned_frd)
        tilt = math.degrees(math.acos(clamp(math.cos(r) * math.cos(pt), -1.0, 1.0)))
        has_batt = p.effective("BATT_MONITOR") != 0
        state = ArmState(
            t_boot_s=self.copter.t_boot_s,
            arming_check=p.get_int("ARMING_CHECK"),
            mode=self.copter.mode,
            frame_class=int(p.effective("FRAME_CLASS")),
            position_ok=self.ekf.position_ok,
            altitude_ok=self.ekf.altitude_ok,
            tilt_deg=tilt,
            angle_max_deg=p.get("ANGLE_MAX") * 0.01,
            battery_v=self.battery.voltage_v if has_batt else None,
            batt_arm_volt=p.get("BATT_ARM_VOLT"),
        )
        return arm_refusal(state, forced, self.config.timeline)

    def _do_arm(self) -> None:
        c = self.copter
        yaw = q_yaw(self.ekf.est.q_ned_frd)
        c.armed = True
        c.auto_armed = False
        self.in_arming_delay = True
        self.arm_time_s = c.t_boot_s
        self._disarm_since = c.t_boot_s
        self.land.set_land_complete(True)
        self.att.reset(q_from_euler(0.0, 0.0, yaw))
        self.att.reset_integrators()
        if c.home is not None and self.ekf.position_ok:
            self._set_home_here()
        self._say(Severity.INFO, "Arming motors")
        self.modes.on_armed(yaw)

    def disarm(self) -> None:
        """Disarm now (a mode that has landed, auto-disarm, a failsafe)."""
        self.copter.armed = False
        self.copter.auto_armed = False
        self.in_arming_delay = False
        self.land.set_land_complete(True)
        self._say(Severity.INFO, "Disarming motors")
        if self.params.get_int("MOT_HOVER_LEARN") == 2:
            # "learn and save": the learnt hover throttle is saved, and so announced.
            self.param_notices.append("MOT_THST_HOVER")

    def _auto_disarm(self, tb: float) -> None:
        delay = self.params.get("DISARM_DELAY")
        if not self.copter.armed or delay <= 0.0 or not self.land.land_complete:
            self._disarm_since = tb
            return
        if self._disarm_since is None:
            self._disarm_since = tb
        if tb - self._disarm_since >= delay - 1e-9:
            self.disarm()

    # -- internals: failsafes -----------------------------------------------------------

    def _failsafes(self, tb: float) -> None:
        p = self.params
        fs = self.failsafe
        # EKF: a mode that needs a position has lost it for a second.
        if self.copter.armed and self.copter.mode.requires_position and not self.ekf.position_ok:
            if self._pos_lost_since is None:
                self._pos_lost_since = tb
            if not fs.ekf and tb - self._pos_lost_since >= EKF_FAILSAFE_S:
                fs.ekf = True
                self._say(Severity.CRITICAL, "EKF variance")
                action = p.get_int("FS_EKF_ACTION")
                if action == 2:
                    self._failsafe_mode(CopterMode.ALT_HOLD, "EKF Failsafe")
                else:
                    self._failsafe_land("EKF Failsafe")
        else:
            self._pos_lost_since = None
            if fs.ekf and self.ekf.position_ok:
                fs.ekf = False
                self._say(Severity.CRITICAL, "EKF Failsafe Cleared")
        # Battery: below BATT_LOW_VOLT / BATT_CRT_VOLT for BATT_LOW_TIMER.
        if p.effective("BATT_MONITOR") != 0:
            timer = p.get("BATT_LOW_TIMER")
            low, crt = p.get("BATT_LOW_VOLT"), p.get("BATT_CRT_VOLT")
            v = self.battery.voltage_v
            if crt > 0.0 and v < crt:
                self._batt_crt_since = tb if self._batt_crt_since is None else self._batt_crt_since
                if not fs.battery_critical and tb - self._batt_crt_since >= timer:
                    fs.battery_critical = True
                    self._say(Severity.CRITICAL, f"Battery 1 is critical {v:.2f}V used "
                              f"{self.battery.consumed_mah:.0f} mAh")
                    self._battery_action(p.get_int("BATT_FS_CRT_ACT"))
            else:
                self._batt_crt_since = None
            if low > 0.0 and v < low:
                self._batt_low_since = tb if self._batt_low_since is None else self._batt_low_since
                if not fs.battery_low and tb - self._batt_low_since >= timer:
                    fs.battery_low = True
                    self._say(Severity.WARNING, f"Battery 1 is low {v:.2f}V used "
                              f"{self.battery.consumed_mah:.0f} mAh")
                    self._battery_action(p.get_int("BATT_FS_LOW_ACT"))
            else:
                self._batt_low_since = None
        # GCS: no heartbeat from MAV_GCS_SYSID for FS_GCS_TIMEOUT once one was seen.
        enable = p.get_int("FS_GCS_ENABLE")
        last = self._gcs_last_s
        if enable and self.copter.armed and last is not None:
            if not fs.gcs and tb - last > p.get("FS_GCS_TIMEOUT"):
                fs.gcs = True
                self._say(Severity.CRITICAL, "GCS Failsafe")
                if self.land.land_complete:
                    self.disarm()
                elif enable == 5:
                    self._failsafe_land("GCS Failsafe")
                else:
                    self._failsafe_rtl("GCS Failsafe")
            elif fs.gcs and tb - last <= p.get("FS_GCS_TIMEOUT"):
                fs.gcs = False
                self._say(Severity.CRITICAL, "GCS Failsafe Cleared")

    def _battery_action(self, action: int) -> None:
        if not self.copter.armed:
            return
        if self.land.land_complete:
            self.disarm()
        elif action == 1:
            self._failsafe_land("Battery Failsafe")
        elif action in (2, 3, 4):
            self._failsafe_rtl("Battery Failsafe")
        elif action == 5:
            self.disarm()

    def _failsafe_land(self, why: str) -> None:
        self._failsafe_mode(CopterMode.LAND, why)
        self.modes.pause_landing(self.copter.t_boot_s + LAND_PAUSE_S)

    def _failsafe_rtl(self, why: str) -> None:
        if self.ekf.position_ok and self.copter.home is not None:
            self._failsafe_mode(CopterMode.RTL, why)
        else:
            self._failsafe_land(why)

    def _failsafe_mode(self, mode: CopterMode, why: str) -> None:
        if self.copter.mode is not mode:
            self.modes.enter(mode)
            self._say(Severity.WARNING, f"{why}: changed to {mode.label} mode")

    def _set_home_here(self) -> None:
        e = self.ekf.est
        g = self.local_to_global(e.p_ned)
        if g is None:
            return
        self.copter.home = Home(e.p_ned, q_yaw(e.q_ned_frd), *g)

    # -- internals: hover learning ------------------------------------------------------

    def _hover_learn(self, dt: float) -> None:
        """MOT_HOVER_LEARN as ``Copter::update_throttle_hover`` (ArduCopter/Attitude.cpp):
        armed, not landed, not a manual-throttle mode, the desired climb rate zero
        (``is_zero(pos_control->get_vel_desired_cms().z)``), level within 5 degrees and
        the vertical speed under 0.6 m/s. The climb-rate test holds in every mode: in
        GUIDED_NOGPS with thrust (GUID_OPTIONS 8) the vertical controller never runs and
        its desired rate keeps the EKF's vertical speed of the moment the motors spooled
        up, so learning happens there only if that number was exactly zero."""
        p = self.params
        if p.get_int("MOT_HOVER_LEARN") == 0 or not self.copter.armed:
            return
        m = self.motors
        if m.spool is not SpoolState.THROTTLE_UNLIMITED or self.land.land_complete:
            return
        if self.copter.mode.has_manual_throttle:
            return
        if abs(self.zc.vz_desired) >= FLT_EPSILON:
            return  # climbing or descending on purpose, or the rate frozen at spool-up
        e = self.ekf.est
        r, pt, _ = q_to_euler(e.q_ned_frd)
        if m.throttle <= 0.0 or abs(e.v_ned[2]) >= 0.6:
            return
        if abs(math.degrees(r)) >= 5.0 or abs(math.degrees(pt)) >= 5.0:
            return
        hover = p.get("MOT_THST_HOVER")
        hover += dt / (dt + HOVER_LEARN_TC_S) * (m.throttle - hover)
        p.set("MOT_THST_HOVER", clamp(hover, HOVER_MIN, HOVER_MAX))


def _lpf_gain(cutoff_hz: float, dt_s: float) -> float:
    """Gain of a first-order low-pass step (1: no filter)."""
    if cutoff_hz <= 0.0 or dt_s <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt_s / (rc + dt_s)

