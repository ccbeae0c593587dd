"""The true vehicle: a 6-DOF rigid body driven by four lagged rotors.

What is integrated: position and velocity of the combined centre of mass (NED),
attitude quaternion ``q_ned_frd`` (w first) and body rates, with RK4 at internal steps
of at most ``env.integration_step_s`` (1 ms). Within one internal step the rotor thrusts,
wind, ground-effect gain and external wrenches are held (the rotor lag is integrated
exactly between steps); everything that depends on the state (thrust direction, drag,
contact, gyroscopic terms) is evaluated at every RK4 stage.

What is reported (``state``) is the vehicle's own CoG (the body origin: where the
motion-capture markers and the IMU are), which differs from the combined centre of
mass as soon as an off-centre payload is attached.

Forces: rotor thrust along -z body, rotor drag torques, linear airframe drag on the
air-relative velocity (body axes), rotational damping, gravity, ground contact
(stiff damped penalty springs at the four fingertips with bounded viscous friction),
external wrenches (e.g. sloshing water). Rotor model and parameters: ``VehicleParams``.
A vehicle at rest on a surface with its rotors (nearly) stopped is held still, as static
friction would, and not integrated until the thrust exceeds 5 % of its weight.

The inner loop is plain Python floats: numpy on 3-vectors costs more than the maths.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sav_offboard.frames import FloatArray, euler_to_quat
from sitl.battery import BatteryModel, BatteryState
from sitl.payload import MassProperties, Payload, combine_mass_properties
from sitl.vehicle import QUAD_X_SPIN, EnvironmentParams, Terrain, VehicleParams
from sitl.wind import WindModel


class PlantError(RuntimeError):
    """The integration produced a non-finite state (a bug or absurd parameters)."""


@dataclass(frozen=True)
class RigidBodyState:
    """The truth at the vehicle's own CoG (body origin).

    p_ned: position (3,), m, NED. v_ned: velocity (3,), m/s, NED.
    q_ned_frd: attitude (4,), w first, rotates FRD into NED. w_frd: body rates (3,), rad/s.
    """

    p_ned: FloatArray
    v_ned: FloatArray
    q_ned_frd: FloatArray
    w_frd: FloatArray


@dataclass(frozen=True)
class ExternalWrench:
    """A force and torque held on the vehicle until replaced or cleared.

    force_frd_n: force (3,), N, body FRD, applied at point_frd_m (3,), m, relative to the
    vehicle's own CoG. torque_frd_nm: extra pure torque (3,), N m, FRD.
    """

    force_frd_n: tuple[float, float, float]
    point_frd_m: tuple[float, float, float]
    torque_frd_nm: tuple[float, float, float]


_Deriv = Callable[..., tuple[float, ...]]
_Vec3 = tuple[float, float, float]
_StateFloats = tuple[_Vec3, _Vec3, tuple[float, float, float, float], _Vec3]


class Plant:
    """The simulated vehicle. Call ``step(motor_cmd, dt_s)`` to advance time."""

    def __init__(
        self,
        vehicle: VehicleParams,
        env: EnvironmentParams,
        rng: np.random.Generator,
        p0_ned: Sequence[float] = (0.0, 0.0, 0.0),
        yaw0_rad: float = 0.0,
    ) -> None:
        self._veh = vehicle
        self._env = env
        self._terrain = Terrain(vehicle, env)
        self._has_surfaces = bool(self._terrain.surfaces)
        self._wind_model = WindModel(env.wind, rng)
        self._wind = self._wind_model.wind_ned_m_s
        self._battery = BatteryModel(vehicle.battery)
        self._payloads: dict[str, Payload] = {}
        self._wrenches: dict[str, ExternalWrench] = {}
        self._rotors_o = vehicle.rotor_positions_frd_m()
        self._contacts_o = vehicle.contact_points_frd_m()
        self._tmax_nominal = tuple(
            vehicle.max_thrust_per_rotor_n * s for s in vehicle.rotor_thrust_scale
        )
        cx, cy, cz = vehicle.cog_offset_frd_m
        self._rotor_center_o = (-cx, -cy, vehicle.rotor_z_frd_m - cz)
        self._rotor_area_m2 = math.pi * vehicle.rotor_radius_m**2
        # Momentum theory: induced power T^1.5 / sqrt(2 rho A) per rotor.
        self._induced_k = 1.0 / math.sqrt(2.0 * env.air_density_kg_m3 * self._rotor_area_m2)
        v = vehicle
        self._ge_consts = (
            v.ground_effect, v.ground_effect_max_gain, 1.0 - 1.0 / v.ground_effect_max_gain,
            0.25 * v.rotor_radius_m, 0.0, 0.0, 0.0,
        )
        self._sub_dt = -1.0
        self._sub = (1, 0.0, 0.0, 0.0)

        self.t_s = 0.0
        self._u: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
        self._thrust: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
        qw0, qx0, qy0, qz0 = (float(x) for x in euler_to_quat(0.0, 0.0, float(yaw0_rad)))
        self._q: tuple[float, float, float, float] = (qw0, qx0, qy0, qz0)
        self._w: _Vec3 = (0.0, 0.0, 0.0)
        # The state is kept at the combined CoM; with no payload it is the body origin.
        self._c = (0.0, 0.0, 0.0)
        p0 = tuple(float(x) for x in p0_ned)
        if len(p0) != 3:
            raise ValueError("p0_ned needs 3 values")
        self._p: tuple[float, ...] = p0
        self._v: tuple[float, ...] = (0.0, 0.0, 0.0)
        self._wind_next = self._wind_model.next_update_s
        self._battery_period_s = 0.01
        self._battery_next_s = self._battery_period_s
        self._battery_dt_s = 0.0
        self._set_voltage_factor()
        self._update_mass_properties()
        self._thrust = self._thrust_now()
        self._resting = False
        self._dirty = True
        self._state_cache: RigidBodyState | None = None
        self._floats_cache: _StateFloats | None = None

    # ------------------------------------------------------------------ stepping

    def step(self, motor_cmd: Sequence[float], dt_s: float) -> None:
        """Advance by ``dt_s`` (s) holding ``motor_cmd`` (4 values, PX4 motor order,
        clamped to [0, 1]; non-finite counts as 0) with internal RK4 steps <= 1 ms."""
        if dt_s != self._sub_dt:
            self._set_substep(dt_s)
            if dt_s == 0.0:
                return
        if len(motor_cmd) != 4:
            raise ValueError(f"motor_cmd needs 4 values, got {len(motor_cmd)}")
        m0, m1, m2, m3 = motor_cmd
        # _clamp01 inlined: four calls per step are a measurable share of an air step.
        c0 = float(m0)
        c0 = (1.0 if c0 > 1.0 else c0) if c0 > 0.0 else 0.0
        c1 = float(m1)
        c1 = (1.0 if c1 > 1.0 else c1) if c1 > 0.0 else 0.0
        c2 = float(m2)
        c2 = (1.0 if c2 > 1.0 else c2) if c2 > 0.0 else 0.0
        c3 = float(m3)
        c3 = (1.0 if c3 > 1.0 else c3) if c3 > 0.0 else 0.0
        n, h, aup, adn = self._sub
        h2 = 0.5 * h
        h6 = h / 6.0

        tm0, tm1, tm2, tm3 = self._tmax_now
        a0x, a0y, a0z, a1x, a1y, a1z, a2x, a2y, a2z, a3x, a3y, a3z = self._arms_flat
        u0, u1, u2, u3 = self._u
        deriv = self._deriv
        terrain = self._terrain
        has_surfaces = self._has_surfaces
        floor_z = terrain.floor_z_ned_m
        reach = self._contact_reach
        ge_on, ge_max, ge_lim, rr4, rcx, rcy, rcz = self._ge_consts
        efx, efy, efz, etx, ety, etz = self._ext
        cx, cy, _cz = self._c

        px, py, pz = self._p
        vx, vy, vz = self._v
        qw, qx, qy, qz = self._q
        wx, wy, wz = self._w
        t = self.t_s
        wind_model = self._wind_model
        wind_next = self._wind_next
        wnx, wny, wnz = self._wind
        t0 = t1 = t2 = t3 = 0.0
        resting = self._resting
        wake_thrust = self._wake_thrust_n if not self._wrenches else 0.0

        for _ in range(n):
            d = c0 - u0
            u0 += d * (aup if d > 0.0 else adn)
            d = c1 - u1
            u1 += d * (aup if d > 0.0 else adn)
            d = c2 - u2
            u2 += d * (aup if d > 0.0 else adn)
            d = c3 - u3
            u3 += d * (aup if d > 0.0 else adn)
            if t >= wind_next:
                wnx, wny, wnz = wind_model.advance(t)
                wind_next = wind_model.next_update_s
            if has_surfaces:
                # The body origin decides the surface below (the CoM is mm away).
                floor_z = terrain.z_ned_at(px - cx, py - cy)
            gain = 1.0
            if ge_on:
                h_rot = floor_z - (pz + 2.0 * (qx * qz - qw * qy) * rcx
                                   + 2.0 * (qy * qz + qw * qx) * rcy
                                   + (1.0 - 2.0 * (qx * qx + qy * qy)) * rcz)
                if h_rot <= 0.0:
                    gain = ge_max
                else:
                    ratio2 = (rr4 / h_rot) ** 2
                    gain = ge_max if ratio2 >= ge_lim else 1.0 / (1.0 - ratio2)
            t0 = u0 * tm0 * gain
            t1 = u1 * tm1 * gain
            t2 = u2 * tm2 * gain
            t3 = u3 * tm3 * gain
            if resting:
                if t0 + t1 + t2 + t3 <= wake_thrust:
                    t += h
                    continue
                resting = False
            fzb = efz - (t0 + t1 + t2 + t3)
            tqx = etx + a0x * t0 + a1x * t1 + a2x * t2 + a3x * t3
            tqy = ety + a0y * t0 + a1y * t1 + a2y * t2 + a3y * t3
            tqz = etz + a0z * t0 + a1z * t1 + a2z * t2 + a3z * t3
            contact = pz + reach > floor_z

            ax1, ay1, az1, qw1, qx1, qy1, qz1, wx1, wy1, wz1 = deriv(
                pz, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz,
                efx, efy, fzb, tqx, tqy, tqz, wnx, wny, wnz, floor_z, contact)
            vx2 = vx + h2 * ax1
            vy2 = vy + h2 * ay1
            vz2 = vz + h2 * az1
            ax2, ay2, az2, qw2, qx2, qy2, qz2, wx2, wy2, wz2 = deriv(
                pz + h2 * vz, vx2, vy2, vz2,
                qw + h2 * qw1, qx + h2 * qx1, qy + h2 * qy1, qz + h2 * qz1,
                wx + h2 * wx1, wy + h2 * wy1, wz + h2 * wz1,
                efx, efy, fzb, tqx, tqy, tqz, wnx, wny, wnz, floor_z, contact)
            vx3 = vx + h2 * ax2
            vy3 = vy + h2 * ay2
            vz3 = vz + h2 * az2
            ax3, ay3, az3, qw3, qx3, qy3, qz3, wx3, wy3, wz3 = deriv(
                pz + h2 * vz2, vx3, vy3, vz3,
                qw + h2 * qw2, qx + h2 * qx2, qy + h2 * qy2, qz + h2 * qz2,
                wx + h2 * wx2, wy + h2 * wy2, wz + h2 * wz2,
                efx, efy, fzb, tqx, tqy, tqz, wnx, wny, wnz, floor_z, contact)
            vx4 = vx + h * ax3
            vy4 = vy + h * ay3
            vz4 = vz + h * az3
            ax4, ay4, az4, qw4, qx4, qy4, qz4, wx4, wy4, wz4 = deriv(
                pz + h * vz3, vx4, vy4, vz4,
                qw + h * qw3, qx + h * qx3, qy + h * qy3, qz + h * qz3,
                wx + h * wx3, wy + h * wy3, wz + h * wz3,
                efx, efy, fzb, tqx, tqy, tqz, wnx, wny, wnz, floor_z, contact)

            px += h6 * (vx + 2.0 * (vx2 + vx3) + vx4)
            py += h6 * (vy + 2.0 * (vy2 + vy3) + vy4)
            pz += h6 * (vz + 2.0 * (vz2 + vz3) + vz4)
            vx += h6 * (ax1 + 2.0 * (ax2 + ax3) + ax4)
            vy += h6 * (ay1 + 2.0 * (ay2 + ay3) + ay4)
            vz += h6 * (az1 + 2.0 * (az2 + az3) + az4)
            qw += h6 * (qw1 + 2.0 * (qw2 + qw3) + qw4)
            qx += h6 * (qx1 + 2.0 * (qx2 + qx3) + qx4)
            qy += h6 * (qy1 + 2.0 * (qy2 + qy3) + qy4)
            qz += h6 * (qz1 + 2.0 * (qz2 + qz3) + qz4)
            wx += h6 * (wx1 + 2.0 * (wx2 + wx3) + wx4)
            wy += h6 * (wy1 + 2.0 * (wy2 + wy3) + wy4)
            wz += h6 * (wz1 + 2.0 * (wz2 + wz3) + wz4)
            inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw *= inv
            qx *= inv
            qy *= inv
            qz *= inv
            t += h
            if (contact and wake_thrust > 0.0 and t0 + t1 + t2 + t3 <= wake_thrust
                    and vx * vx + vy * vy + vz * vz + wx * wx + wy * wy + wz * wz < 1e-6
                    and ax1 * ax1 + ay1 * ay1 + az1 * az1 < 2.5e-3
                    and wx1 * wx1 + wy1 * wy1 + wz1 * wz1 < 1e-2):
                # At rest on a surface with the motors (nearly) off: hold the pose, as
                # static friction would (the contact's viscous friction would let gusts
                # creep it along), and skip the integration until the rotors spin up.
                resting = True
                vx = vy = vz = wx = wy = wz = 0.0

        if not math.isfinite(px + py + pz + vx + vy + vz + qw + wx + wy + wz):
            raise PlantError(f"non-finite state at t = {t:.6f} s")
        self._p = (px, py, pz)
        self._v = (vx, vy, vz)
        self._q = (qw, qx, qy, qz)
        self._w = (wx, wy, wz)
        self._u = (u0, u1, u2, u3)
        self._thrust = (t0, t1, t2, t3)
        self._wind = (wnx, wny, wnz)
        self._wind_next = wind_next
        self.t_s = t
        self._resting = resting
        self._dirty = True
        self._state_cache = None
        self._floats_cache = None
        self._battery_dt_s += dt_s
        if t >= self._battery_next_s:
            self._update_battery()

    def settle_motors(self, motor_cmd: Sequence[float]) -> None:
        """Set the lagged rotor state to ``motor_cmd`` (4 values in [0, 1]) as if it had
        been held for long (start a test in trimmed flight without a spin-up transient)."""
        if len(motor_cmd) != 4:
            raise ValueError("motor_cmd needs 4 values")
        self._u = tuple(_clamp01(float(c)) for c in motor_cmd)
        self._thrust = self._thrust_now()
        self._resting = False
        self._dirty = True
        self._state_cache = None
        self._floats_cache = None

    # ------------------------------------------------------------------ payloads

    def attach_payload(
        self,
        name: str,
        mass_kg: float,
        offset_frd_m: Sequence[float],
        inertia_kg_m2: Sequence[float] | None = None,
    ) -> None:
        """Fix a payload of ``mass_kg`` (kg) with its CoG at ``offset_frd_m`` (3,), m, FRD,
        relative to the vehicle's own CoG; ``inertia_kg_m2`` its principal moments (3,),
        kg m^2 (a point mass if None). The vehicle's pose and velocity are kept."""
        if name in self._payloads:
            raise ValueError(f"payload {name!r} is already attached")
        inertia = (0.0, 0.0, 0.0) if inertia_kg_m2 is None else tuple(inertia_kg_m2)
        off = tuple(float(v) for v in offset_frd_m)
        payload = Payload(
            name, float(mass_kg), (off[0], off[1], off[2]),
            (float(inertia[0]), float(inertia[1]), float(inertia[2])),
        )
        self._payloads[name] = payload
        self._rebase(self._update_mass_properties)

    def detach_payload(self, name: str) -> None:
        """Remove the payload ``name`` (KeyError if none is attached by that name)."""
        if name not in self._payloads:
            raise KeyError(f"no payload {name!r} attached")
        del self._payloads[name]
        self._rebase(self._update_mass_properties)

    @property
    def payloads(self) -> dict[str, Payload]:
        """Attached payloads by name (a copy)."""
        return dict(self._payloads)

    @property
    def mass_properties(self) -> MassProperties:
        """Mass, combined CoG (relative to the body origin, FRD) and inertia now."""
        return self._mp

    @property
    def total_mass_kg(self) -> float:
        """Vehicle plus payloads, kg."""
        return self._mp.mass_kg

    # ------------------------------------------------------------------ external wrenches

    def set_external_wrench(
        self,
        name: str,
        force_frd_n: Sequence[float],
        point_frd_m: Sequence[float] = (0.0, 0.0, 0.0),
        torque_frd_nm: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Hold a body-frame force (3,), N, at ``point_frd_m`` (3,), m from the body origin,
        plus a pure torque (3,), N m, until replaced or cleared; wrenches add up."""
        f = tuple(float(v) for v in force_frd_n)
        r = tuple(float(v) for v in point_frd_m)
        m = tuple(float(v) for v in torque_frd_nm)
        self._wrenches[name] = ExternalWrench((f[0], f[1], f[2]), (r[0], r[1], r[2]),
                                              (m[0], m[1], m[2]))
        self._sum_wrenches()

    def clear_external_wrench(self, name: str) -> None:
        """Remove the wrench ``name`` (no error if there is none)."""
        self._wrenches.pop(name, None)
        self._sum_wrenches()

    # ------------------------------------------------------------------ outputs

    @property
    def state(self) -> RigidBodyState:
        """The truth at the body origin (the vehicle's own CoG); read-only arrays, the
        same object until the next change."""
        if self._state_cache is None:
            arrays = [np.array(x) for x in self.state_floats]
            for a in arrays:
                a.flags.writeable = False
            self._state_cache = RigidBodyState(*arrays)
        return self._state_cache

    @property
    def state_floats(self) -> _StateFloats:
        """``state`` as plain floats, for callers that read it every control step (numpy
        arrays of 3 values cost more to build and to index than the values):
        (p_ned (3,) m NED, v_ned (3,) m/s NED, q_ned_frd (4,) w first, w_frd (3,) rad/s)."""
        s = self._floats_cache
        if s is None:
            p, v = self._origin_pv()
            s = self._floats_cache = (p, v, self._q, self._w)
        return s

    @property
    def specific_force_frd(self) -> FloatArray:
        """What an ideal accelerometer at the body origin reads (3,), m/s^2, FRD:
        acceleration minus gravity, about (0, 0, -g) at rest."""
        if self._dirty:
            self._refresh()
        return np.array(self._f_o)

    @property
    def specific_force_frd_floats(self) -> tuple[float, float, float]:
        """``specific_force_frd`` as plain floats (3,), m/s^2, FRD."""
        if self._dirty:
            self._refresh()
        return self._f_o

    @property
    def angular_accel_frd(self) -> FloatArray:
        """Body angular acceleration (3,), rad/s^2, FRD, at the end of the last step."""
        if self._dirty:
            self._refresh()
        return np.array(self._dw)

    @property
    def on_ground(self) -> bool:
        """True while a contact point touches the floor or a surface."""
        if self._dirty:
            self._refresh()
        return self._on_ground

    @property
    def battery(self) -> BatteryState:
        """Voltage, current and remaining charge now."""
        return self._battery.state

    def drop_battery(self, remaining: float) -> None:
        """The pack's state of charge falls to ``remaining`` (0..1) now (a failing cell);
        the voltage, and with it the rotors' thrust, follow."""
        self._battery.set_remaining(remaining)
        self._set_voltage_factor()

    @property
    def wind_ned_m_s(self) -> FloatArray:
        """Wind at the vehicle now (3,), m/s, NED."""
        return np.array(self._wind)

    @property
    def motor_state(self) -> FloatArray:
        """Lagged rotor commands (4,), 0..1, PX4 motor order."""
        return np.array(self._u)

    @property
    def rotor_thrust_n(self) -> FloatArray:
        """True thrust of each rotor now (4,), N, PX4 order (battery and ground effect in)."""
        return np.array(self._thrust)

    @property
    def max_thrust_n(self) -> float:
        """Total thrust at command 1 with the battery now, N (no ground effect)."""
        return float(sum(self._tmax_now))

    @property
    def ground_effect_gain(self) -> float:
        """Thrust gain of the surface below the rotors now (1 far from it)."""
        return self._ground_effect_gain()

    @property
    def terrain(self) -> Terrain:
        """The floor and surfaces the plant stands on."""
        return self._terrain

    @property
    def vehicle(self) -> VehicleParams:
        """The true vehicle parameters."""
        return self._veh

    @property
    def env(self) -> EnvironmentParams:
        """The true environment parameters."""
        return self._env

    def hover_motor_cmd(self) -> tuple[float, float, float, float]:
        """Motor commands (PX4 order) that hold the vehicle level and still right here,
        now: thrust equal to the weight, no torque about the combined CoG, battery and
        ground effect as they are. Raises ValueError if it needs commands outside [0, 1]."""
        a = np.ones((4, 4))
        for i, arm in enumerate(self._arms):
            a[1, i], a[2, i], a[3, i] = arm
        b = np.array([self._mp.mass_kg * self._env.gravity_m_s2, 0.0, 0.0, 0.0])
        b[1:] -= np.array(self._ext[3:])
        b[0] += self._ext[2]
        thrust = np.linalg.solve(a, b)
        gain = self._ground_effect_gain()
        cmd = [float(thrust[i]) / (self._tmax_now[i] * gain) for i in range(4)]
        if not all(0.0 <= c <= 1.0 for c in cmd):
            raise ValueError(f"the vehicle cannot hover here: commands {cmd}")
        return cmd[0], cmd[1], cmd[2], cmd[3]

    @property
    def hover_thrust_norm(self) -> float:
        """Mean normalised motor command that hovers now (the true MPC_THR_HOVER)."""
        return sum(self.hover_motor_cmd()) / 4.0

    # ------------------------------------------------------------------ internals

    def _set_substep(self, dt_s: float) -> None:
        if not dt_s >= 0.0 or not math.isfinite(dt_s):
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
        if dt_s == 0.0:
            return
        n = max(1, math.ceil(dt_s / self._env.integration_step_s - 1e-9))
        h = dt_s / n
        self._sub = (n, h, 1.0 - math.exp(-h / self._veh.motor_tau_up_s),
                     1.0 - math.exp(-h / self._veh.motor_tau_down_s))
        self._sub_dt = dt_s

    def _set_voltage_factor(self) -> None:
        v = self._battery.voltage_v
        vf = (v / self._veh.thrust_ref_voltage_v) ** self._veh.thrust_voltage_exponent
        n0, n1, n2, n3 = self._tmax_nominal
        self._tmax_now: tuple[float, float, float, float] = (n0 * vf, n1 * vf, n2 * vf, n3 * vf)

    def _update_battery(self) -> None:
        self._battery.step(self._motor_current_a(), self._battery_dt_s)
        self._battery_dt_s = 0.0
        period = self._battery_period_s
        self._battery_next_s = (math.floor(self.t_s / period + 1e-9) + 1) * period
        self._set_voltage_factor()

    def _thrust_now(self) -> tuple[float, ...]:
        gain = self._ground_effect_gain()
        return tuple(u * t * gain for u, t in zip(self._u, self._tmax_now, strict=True))

    def _motor_current_a(self) -> float:
        sqrt = math.sqrt
        power_w = 0.0
        for t in self._thrust:
            if t > 0.0:
                power_w += t * sqrt(t)
        power_w *= self._induced_k
        power_w /= self._veh.propulsion_efficiency
        v = max(self._battery.voltage_v, 1.0)
        return power_w / v

    def _ground_effect_gain(self) -> float:
        if not self._veh.ground_effect:
            return 1.0
        qw, qx, qy, qz = self._q
        r20 = 2.0 * (qx * qz - qw * qy)
        r21 = 2.0 * (qy * qz + qw * qx)
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        rcx, rcy, rcz = self._rotor_center_c
        px, py, pz = self._p
        floor_z = self._terrain.z_ned_at(px - self._c[0], py - self._c[1])
        h_rot = floor_z - (pz + r20 * rcx + r21 * rcy + r22 * rcz)
        gmax = self._veh.ground_effect_max_gain
        if h_rot <= 0.0:
            return gmax
        ratio2 = (0.25 * self._veh.rotor_radius_m / h_rot) ** 2
        return gmax if ratio2 >= 1.0 - 1.0 / gmax else 1.0 / (1.0 - ratio2)

    def _rotation(self) -> tuple[float, ...]:
        qw, qx, qy, qz = self._q
        return (
            1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy),
            2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx),
            2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy),
        )

    def _origin_pv(self) -> tuple[_Vec3, _Vec3]:
        """Body-origin position and velocity from the CoM state."""
        r = self._rotation()
        c0, c1, c2 = self._c
        wx, wy, wz = self._w
        # Body origin relative to the CoM is -c.
        ox, oy, oz = -c0, -c1, -c2
        vbx, vby, vbz = wy * oz - wz * oy, wz * ox - wx * oz, wx * oy - wy * ox
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
        px, py, pz = self._p
        vx, vy, vz = self._v
        p = (px + r00 * ox + r01 * oy + r02 * oz,
             py + r10 * ox + r11 * oy + r12 * oz,
             pz + r20 * ox + r21 * oy + r22 * oz)
        v = (vx + r00 * vbx + r01 * vby + r02 * vbz,
             vy + r10 * vbx + r11 * vby + r12 * vbz,
             vz + r20 * vbx + r21 * vby + r22 * vbz)
        return p, v

    def _rebase(self, change: Callable[[], None]) -> None:
        """Apply a change of the mass properties keeping the body origin's motion."""
        p_o, v_o = self._origin_pv()
        change()
        r = self._rotation()
        c0, c1, c2 = self._c
        wx, wy, wz = self._w
        vbx, vby, vbz = wy * c2 - wz * c1, wz * c0 - wx * c2, wx * c1 - wy * c0
        self._p = tuple(p_o[i] + r[3 * i] * c0 + r[3 * i + 1] * c1 + r[3 * i + 2] * c2
                        for i in range(3))
        self._v = tuple(v_o[i] + r[3 * i] * vbx + r[3 * i + 1] * vby + r[3 * i + 2] * vbz
                        for i in range(3))
        self._dirty = True
        self._state_cache = None
        self._floats_cache = None

    def _update_mass_properties(self) -> None:
        veh = self._veh
        mp = combine_mass_properties(veh.mass_kg, veh.inertia_kg_m2, self._payloads.values())
        self._mp = mp
        c = mp.cog_frd_m
        self._c = c
        kq = veh.torque_per_thrust_m
        arms = []
        for (rx, ry, _rz), spin in zip(self._rotors_o, QUAD_X_SPIN, strict=True):
            # r x (0, 0, -T) = (-ry T, rx T, 0) about the combined CoG, plus drag torque.
            arms.append((-(ry - c[1]), rx - c[0], spin * kq))
        self._arms = tuple(arms)
        a0x, a0y, a0z, a1x, a1y, a1z, a2x, a2y, a2z, a3x, a3y, a3z = (x for a in arms for x in a)
        self._arms_flat = (a0x, a0y, a0z, a1x, a1y, a1z, a2x, a2y, a2z, a3x, a3y, a3z)
        rc = self._rotor_center_o
        self._rotor_center_c = (rc[0] - c[0], rc[1] - c[1], rc[2] - c[2])
        self._ge_consts = (*self._ge_consts[:4], *self._rotor_center_c)
        contacts = tuple((x - c[0], y - c[1], z - c[2]) for x, y, z in self._contacts_o)
        self._contact_reach = max(math.sqrt(x * x + y * y + z * z) for x, y, z in contacts) + 0.01
        inertia = np.array(mp.inertia_kg_m2)
        self._wake_thrust_n = 0.05 * mp.mass_kg * self._env.gravity_m_s2
        self._resting = False
        self._deriv = _make_deriv(
            mp.mass_kg, inertia, np.linalg.inv(inertia), veh, self._env, contacts
        )
        self._sum_wrenches()

    def _sum_wrenches(self) -> None:
        c = self._c
        f = [0.0, 0.0, 0.0]
        m = [0.0, 0.0, 0.0]
        for w in self._wrenches.values():
            fx, fy, fz = w.force_frd_n
            rx, ry, rz = (w.point_frd_m[i] - c[i] for i in range(3))
            f[0] += fx
            f[1] += fy
            f[2] += fz
            m[0] += ry * fz - rz * fy + w.torque_frd_nm[0]
            m[1] += rz * fx - rx * fz + w.torque_frd_nm[1]
            m[2] += rx * fy - ry * fx + w.torque_frd_nm[2]
        self._ext = (f[0], f[1], f[2], m[0], m[1], m[2])
        self._resting = False
        self._dirty = True
        self._state_cache = None
        self._floats_cache = None

    def _refresh(self) -> None:
        """Outputs that need one more evaluation: specific force, angular acceleration,
        contact flag (computed on demand: a caller may step faster than it reads)."""
        px, py, pz = self._p
        vx, vy, vz = self._v
        qw, qx, qy, qz = self._q
        wx, wy, wz = self._w
        c = self._c
        floor_z = self._terrain.z_ned_at(px - c[0], py - c[1])
        efx, efy, efz, etx, ety, etz = self._ext
        a0x, a0y, a0z, a1x, a1y, a1z, a2x, a2y, a2z, a3x, a3y, a3z = self._arms_flat
        t0, t1, t2, t3 = self._thrust
        # Subtracted rotor by rotor (step() sums the thrusts first): the order sets the
        # last bit of the output.
        fzb = efz - t0 - t1 - t2 - t3
        tqx = etx + a0x * t0 + a1x * t1 + a2x * t2 + a3x * t3
        tqy = ety + a0y * t0 + a1y * t1 + a2y * t2 + a3y * t3
        tqz = etz + a0z * t0 + a1z * t1 + a2z * t2 + a3z * t3
        contact = pz + self._contact_reach > floor_z
        wnx, wny, wnz = self._wind
        k = self._deriv(pz, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz,
                        efx, efy, fzb, tqx, tqy, tqz, wnx, wny, wnz, floor_z, contact)
        g = self._env.gravity_m_s2
        an, ae, ad = k[0], k[1], k[2] - g
        if self._resting:
            # Held by static friction: no acceleration by definition.
            an, ae, ad = 0.0, 0.0, -g
            k = (*k[:7], 0.0, 0.0, 0.0)
        r = self._rotation()
        fbx = r[0] * an + r[3] * ae + r[6] * ad
        fby = r[1] * an + r[4] * ae + r[7] * ad
        fbz = r[2] * an + r[5] * ae + r[8] * ad
        dwx, dwy, dwz = k[7], k[8], k[9]
        ox, oy, oz = -c[0], -c[1], -c[2]
        # a_origin = a_com + dw x o + w x (w x o), o = origin relative to the CoM (body).
        wox, woy, woz = wy * oz - wz * oy, wz * ox - wx * oz, wx * oy - wy * ox
        self._f_o = (
            fbx + (dwy * oz - dwz * oy) + (wy * woz - wz * woy),
            fby + (dwz * ox - dwx * oz) + (wz * wox - wx * woz),
            fbz + (dwx * oy - dwy * ox) + (wx * woy - wy * wox),
        )
        self._dw = (dwx, dwy, dwz)
        self._on_ground = contact and self._in_contact(floor_z)
        self._dirty = False

    def _in_contact(self, floor_z: float) -> bool:
        r = self._rotation()
        pz = self._p[2]
        c = self._c
        for x, y, z in self._contacts_o:
            x, y, z = x - c[0], y - c[1], z - c[2]
            if pz + r[6] * x + r[7] * y + r[8] * z >= floor_z - 1e-6:
                return True
        return False


def _make_deriv(
    mass_kg: float,
    inertia: FloatArray,
    inertia_inv: FloatArray,
    veh: VehicleParams,
    env: EnvironmentParams,
    contacts: tuple[tuple[float, float, float], ...],
) -> _Deriv:
    """The right-hand side for one set of mass properties, with every constant bound
    as a local of the closure (attribute lookups would dominate the cost).

    It takes only the state the derivative depends on: the horizontal position does not
    enter (the surface below is fixed for the step), so no RK4 stage computes it."""
    inv_m = 1.0 / mass_kg
    g = env.gravity_m_s2
    kdx, kdy, kdz = veh.drag_frd_n_s_m
    kw = veh.angular_drag_n_m_s_rad
    i00, i01, i02, i10, i11, i12, i20, i21, i22 = (float(v) for v in inertia.ravel())
    j00, j01, j02, j10, j11, j12, j20, j21, j22 = (float(v) for v in inertia_inv.ravel())
    gp = env.ground
    k_n, c_n, mu, c_t = gp.stiffness_n_m, gp.damping_n_s_m, gp.friction_coeff, \
        gp.friction_damping_n_s_m
    pts = contacts
    sqrt = math.sqrt

    def deriv(pz: float, vx: float, vy: float, vz: float,
              qw: float, qx: float, qy: float, qz: float, wx: float, wy: float, wz: float,
              fbx0: float, fby0: float, fbz0: float, tqx: float, tqy: float, tqz: float,
              wnx: float, wny: float, wnz: float, floor_z: float, contact: bool,
              ) -> tuple[float, ...]:
        x2 = qx + qx
        y2 = qy + qy
        z2 = qz + qz
        xx = qx * x2
        yy = qy * y2
        zz = qz * z2
        xy = qx * y2
        xz = qx * z2
        yz = qy * z2
        wxq = qw * x2
        wyq = qw * y2
        wzq = qw * z2
        r00 = 1.0 - (yy + zz)
        r01 = xy - wzq
        r02 = xz + wyq
        r10 = xy + wzq
        r11 = 1.0 - (xx + zz)
        r12 = yz - wxq
        r20 = xz - wyq
        r21 = yz + wxq
        r22 = 1.0 - (xx + yy)
        ax = vx - wnx
        ay = vy - wny
        az = vz - wnz
        fbx = fbx0 - kdx * (r00 * ax + r10 * ay + r20 * az)
        fby = fby0 - kdy * (r01 * ax + r11 * ay + r21 * az)
        fbz = fbz0 - kdz * (r02 * ax + r12 * ay + r22 * az)
        tx = tqx - kw * wx
        ty = tqy - kw * wy
        tz = tqz - kw * wz
        fx = r00 * fbx + r01 * fby + r02 * fbz
        fy = r10 * fbx + r11 * fby + r12 * fbz
        fz = r20 * fbx + r21 * fby + r22 * fbz
        if contact:
            for rx, ry, rz in pts:
                zc = pz + r20 * rx + r21 * ry + r22 * rz
                depth = zc - floor_z
                if depth <= 0.0:
                    continue
                # Contact-point velocity: v + R (w x r).
                ux = wy * rz - wz * ry
                uy = wz * rx - wx * rz
                uz = wx * ry - wy * rx
                cvx = vx + r00 * ux + r01 * uy + r02 * uz
                cvy = vy + r10 * ux + r11 * uy + r12 * uz
                cvz = vz + r20 * ux + r21 * uy + r22 * uz
                # The damping term may pull while the point is still below the surface:
                # an overdamped spring-damper then settles without crossing zero, so a
                # drop does not bounce (clamping it to push-only makes contacts bouncy).
                n = k_n * depth + c_n * cvz
                vt = sqrt(cvx * cvx + cvy * cvy)
                fnx = fny = 0.0
                if vt > 1e-9 and n > 0.0:
                    ft = mu * n
                    ft_visc = c_t * vt
                    ft = (ft_visc if ft_visc < ft else ft) / vt  # min() without the call
                    fnx = -ft * cvx
                    fny = -ft * cvy
                fnz = -n
                fx += fnx
                fy += fny
                fz += fnz
                # Torque r x F with F in body axes.
                bx = r00 * fnx + r10 * fny + r20 * fnz
                by = r01 * fnx + r11 * fny + r21 * fnz
                bz = r02 * fnx + r12 * fny + r22 * fnz
                tx += ry * bz - rz * by
                ty += rz * bx - rx * bz
                tz += rx * by - ry * bx
        hx = i00 * wx + i01 * wy + i02 * wz
        hy = i10 * wx + i11 * wy + i12 * wz
        hz = i20 * wx + i21 * wy + i22 * wz
        ex = tx - (wy * hz - wz * hy)
        ey = ty - (wz * hx - wx * hz)
        ez = tz - (wx * hy - wy * hx)
        return (
            fx * inv_m, fy * inv_m, fz * inv_m + g,
            -0.5 * (qx * wx + qy * wy + qz * wz),
            0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy - qx * wz + qz * wx),
            0.5 * (qw * wz + qx * wy - qy * wx),
            j00 * ex + j01 * ey + j02 * ez,
            j10 * ex + j11 * ey + j12 * ez,
            j20 * ex + j21 * ey + j22 * ez,
        )

    return deriv


def _clamp01(x: float) -> float:
    if not x > 0.0:  # also NaN
        return 0.0
    return 1.0 if x > 1.0 else x
