"""Scenarios: one YAML file per simulated experiment, loaded into frozen parameters.

A scenario file holds every parameter of the simulated world (``version: 1``). A file
may start from another with ``extends: <name or relative path>``: mappings merge key by
key, lists and scalars replace. After merging every key of the ``vehicle``, ``env``,
``noise`` and ``gripper`` sections must be present (hover.yaml has them all, with the
paper's numbers in comments); unknown keys and bad values raise ``ScenarioError``
naming the file that set the key and the key's dotted path.

Units are SI with the unit in each key's name; angles are degrees in the file
(``*_deg``) and radians in the loaded parameters.
"""

from __future__ import annotations

import math
import re
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, TypeVar

import numpy as np
import yaml

from sav_offboard.frames import FloatArray
from sitl.battery import BatteryParams
from sitl.faults import BatteryDrop, FaultParams, LinkFault
from sitl.gripper_device import GripperParams
from sitl.mocap_model import MocapParams, MocapSpoof
from sitl.objects import GripperBase, GripperGeometry, ObjectParams, ObjectShape, SloshParams
from sitl.payload import Payload, PayloadAction, PayloadEvent
from sitl.vehicle import EnvironmentParams, GroundParams, Surface, VehicleParams
from sitl.wind import WindParams

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
SCENARIO_VERSION = 1
T = TypeVar("T")


class ScenarioError(ValueError):
    """A scenario file is missing, malformed, or has an unknown key or a bad value."""

    def __init__(self, file: Path | str, key: str, why: str) -> None:
        self.file = str(file)
        self.key = key
        self.why = why
        super().__init__(f"{file}: {key}: {why}")


@dataclass(frozen=True)
class ImuNoiseParams:
    """IMU errors for the flight controller's sensor model (the plant outputs truth).

    accel_noise_std_m_s2: white noise per sample (vibration included), m/s^2.
    gyro_noise_std_rad_s: white noise per sample, rad/s.
    accel_bias_m_s2 / gyro_bias_rad_s: constant biases per FRD axis.
    """

    accel_noise_std_m_s2: float = 0.35
    gyro_noise_std_rad_s: float = math.radians(0.3)
    accel_bias_m_s2: tuple[float, float, float] = (0.06, -0.04, -0.07)
    gyro_bias_rad_s: tuple[float, float, float] = (
        math.radians(0.05), math.radians(-0.03), math.radians(0.02))


@dataclass(frozen=True)
class NoiseParams:
    """Sensor errors: the IMU (used by the flight controller's side) and the mocap.
    fcu_estimate_errors: the flight controller's estimate has the errors a real one
    showed (PX4: ``sitl.px4.ekf2.px4_estimator_config``); off, only the small wander of
    the shared model."""

    imu: ImuNoiseParams = field(default_factory=ImuNoiseParams)
    mocap: MocapParams = field(default_factory=MocapParams)
    fcu_estimate_errors: bool = True

    @classmethod
    def off(cls) -> NoiseParams:
        """No noise, no bias, no latency (dropouts kept off too)."""
        return cls(
            ImuNoiseParams(0.0, 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
            MocapParams(pos_noise_std_m=0.0, att_noise_std_rad=0.0, latency_s=0.0),
            fcu_estimate_errors=False,
        )


@dataclass(frozen=True, eq=False)
class Scenario:
    """A loaded scenario. ``fcu`` holds flight-controller parameters as the FCU believes
    them (PX4 names, e.g. MPC_THR_HOVER), applied over its defaults. The world only: the
    mission flown in it is the daemon's config (sav_offboard/harness/missions.yaml)."""

    name: str
    path: Path
    description: str
    seed: int
    duration_s: float
    start_p_ned: FloatArray
    start_yaw_rad: float
    vehicle: VehicleParams
    env: EnvironmentParams
    noise: NoiseParams
    fcu: Mapping[str, float]
    payload_events: tuple[PayloadEvent, ...]
    gripper: GripperParams
    gripper_geometry: GripperGeometry
    objects: tuple[ObjectParams, ...]
    faults: FaultParams = field(default_factory=FaultParams)
    """Faults of the FCU link, the gripper and the battery (sitl/faults.py); none unless
    the scenario has a ``faults`` section."""

    def rng(self, component: str) -> np.random.Generator:
        """A generator for one component (e.g. "plant", "mocap", "imu", "gripper",
        "grasp"), derived from the seed and the name only: adding a component does not
        change the others' streams."""
        return np.random.default_rng([self.seed, zlib.crc32(component.encode())])

    def without_noise(self) -> Scenario:
        """The same world with no sensor noise, no gusts, no steady wind."""
        env = replace(self.env, wind=WindParams.calm())
        return replace(self, env=env, noise=NoiseParams.off(),
                       gripper=replace(self.gripper, pressure_noise_std_kpa=0.0))


def scenario_names() -> list[str]:
    """Names of the scenarios shipped in sitl/scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a scenario by name (a file in sitl/scenarios) or by path to a YAML file."""
    path = _resolve(name_or_path, SCENARIO_DIR, "scenario")
    data, origins = _load_merged(path, ())
    return _build(path, data, origins)


# ---------------------------------------------------------------------- files and merging

def _resolve(ref: str | Path, base_dir: Path, key: str) -> Path:
    s = str(ref)
    if s.endswith((".yaml", ".yml")) or "/" in s:
        p = Path(s)
        if not p.is_absolute():
            p = (Path.cwd() / p) if key == "scenario" else (base_dir / p)
        if not p.is_file():
            raise ScenarioError(p, key, "no such file")
        return p.resolve()
    p = SCENARIO_DIR / f"{s}.yaml"
    if not p.is_file():
        raise ScenarioError(p, key, f"no scenario {s!r}; known: {', '.join(scenario_names())}")
    return p.resolve()


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys (PyYAML keeps the last one silently)."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return dict(loader.construct_pairs(node))


_UniqueKeyLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass
    except OSError as e:
        raise ScenarioError(path, "<file>", str(e)) from e
    except yaml.YAMLError as e:
        raise ScenarioError(path, "<yaml>", str(e).replace("\n", " ")) from e
    if not isinstance(data, dict):
        raise ScenarioError(path, "<top>", "a scenario file must be a mapping")
    version = data.get("version")
    if version != SCENARIO_VERSION:
        raise ScenarioError(path, "version", f"must be {SCENARIO_VERSION}, got {version!r}")
    return data


def _load_merged(
    path: Path, chain: tuple[Path, ...]
) -> tuple[dict[str, Any], dict[str, Path]]:
    if path in chain:
        raise ScenarioError(path, "extends", "circular: " + " -> ".join(str(p) for p in chain))
    data = _read_yaml(path)
    base_ref = data.pop("extends", None)
    if base_ref is None:
        return data, _origins(data, path, "")
    if not isinstance(base_ref, str):
        raise ScenarioError(path, "extends", "must be a scenario name or a relative path")
    base_path = _resolve(base_ref, path.parent, "extends")
    base, origins = _load_merged(base_path, (*chain, path))
    _merge(base, data, origins, path, "")
    return base, origins


def _origins(data: Any, path: Path, prefix: str) -> dict[str, Path]:
    out = {prefix: path}
    if isinstance(data, dict):
        for k, v in data.items():
            out.update(_origins(v, path, f"{prefix}.{k}" if prefix else str(k)))
    return out


def _merge(base: dict[str, Any], over: dict[str, Any], origins: dict[str, Path],
           path: Path, prefix: str) -> None:
    for k, v in over.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            origins[key] = path
            _merge(base[k], v, origins, path, key)
        else:
            for stale in [o for o in origins if o.startswith(key + ".") or o == key]:
                del origins[stale]
            base[k] = v
            origins.update(_origins(v, path, key))


# ---------------------------------------------------------------------- reading values

class _Section:
    """One mapping of the merged file; records what was read to reject the rest."""

    def __init__(self, data: Any, key: str, origins: dict[str, Path], top: Path) -> None:
        self.key = key
        self._origins = origins
        self._top = top
        if not isinstance(data, dict):
            raise ScenarioError(self.file_of(key), key or "<top>", "must be a mapping")
        self._data = data
        self._used: set[str] = set()
        self._missing: list[str] = []

    def file_of(self, key: str) -> Path:
        k = key
        while True:
            if k in self._origins:
                return self._origins[k]
            if "." not in k and "[" not in k:
                return self._origins.get(k, self._top)
            k = re.sub(r"(\.[^.\[]*|\[\d+\])$", "", k)
            if not k:
                return self._top

    def path(self, name: str) -> str:
        return f"{self.key}.{name}" if self.key else name

    def error(self, name: str, why: str) -> ScenarioError:
        return ScenarioError(self.file_of(self.path(name)), self.path(name), why)

    def has(self, name: str) -> bool:
        return name in self._data

    def get(self, name: str, conv: Callable[[Any], T], default: Any = ...) -> T:
        """Read and convert a key. A missing required key is reported by ``finish``
        (after unknown keys: a misspelt key is the likelier mistake)."""
        self._used.add(name)
        if name not in self._data:
            if default is ...:
                self._missing.append(name)
                return None  # type: ignore[return-value]
            return default
        try:
            return conv(self._data[name])
        except (TypeError, ValueError) as e:
            raise self.error(name, str(e)) from None

    def section(self, name: str) -> _Section | None:
        """A sub-mapping, or None if absent."""
        self._used.add(name)
        if name not in self._data:
            return None
        return _Section(self._data[name], self.path(name), self._origins, self._top)

    def req_section(self, name: str) -> _Section:
        """A required sub-mapping (an empty one if absent: its keys are then missing)."""
        sec = self.section(name)
        if sec is None:
            raise ScenarioError(self._top, self.path(name), "missing (required)")
        return sec

    def list_of_sections(self, name: str) -> list[_Section]:
        self._used.add(name)
        items = self._data.get(name, [])
        if items is None:
            items = []
        if not isinstance(items, list):
            raise self.error(name, "must be a list")
        return [_Section(it, f"{self.path(name)}[{i}]", self._origins, self._top)
                for i, it in enumerate(items)]

    def raw(self, name: str, default: Any = None) -> Any:
        self._used.add(name)
        return self._data.get(name, default)

    def finish(self) -> None:
        unknown = sorted(str(k) for k in self._data if k not in self._used)
        if unknown:
            raise self.error(unknown[0], "unknown key")
        if self._missing:
            raise ScenarioError(self._top, self.path(self._missing[0]), "missing (required)")

    def build(self, cls: Callable[..., T], **kwargs: Any) -> T:
        """Check the section, then construct ``cls(**kwargs)``, reporting its own
        validation against the section."""
        self.finish()
        try:
            return cls(**kwargs)
        except ValueError as e:
            raise ScenarioError(self.file_of(self.key), self.key or "<top>", str(e)) from None


def _num(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f"expected a number, got {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise ValueError(f"expected a finite number, got {v!r}")
    return f


def _pos(v: Any) -> float:
    f = _num(v)
    if f <= 0:
        raise ValueError(f"must be > 0, got {v!r}")
    return f


def _nonneg(v: Any) -> float:
    f = _num(v)
    if f < 0:
        raise ValueError(f"must be >= 0, got {v!r}")
    return f


def _frac(v: Any) -> float:
    f = _num(v)
    if not 0.0 <= f <= 1.0:
        raise ValueError(f"must be in [0, 1], got {v!r}")
    return f


def _int(v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError(f"expected an integer, got {v!r}")
    return v


def _bool(v: Any) -> bool:
    if not isinstance(v, bool):
        raise ValueError(f"expected true or false, got {v!r}")
    return v


def _str(v: Any) -> str:
    if not isinstance(v, str) or not v:
        raise ValueError(f"expected a non-empty string, got {v!r}")
    return v


def _vec(n: int, elem: Callable[[Any], float] = _num) -> Callable[[Any], tuple[float, ...]]:
    def conv(v: Any) -> tuple[float, ...]:
        if not isinstance(v, list) or len(v) != n:
            raise ValueError(f"expected a list of {n} numbers, got {v!r}")
        return tuple(elem(x) for x in v)
    return conv


def _numlist(v: Any) -> tuple[float, ...]:
    if not isinstance(v, list) or not v:
        raise ValueError(f"expected a non-empty list of numbers, got {v!r}")
    return tuple(_num(x) for x in v)


def _deg(conv: Callable[[Any], float]) -> Callable[[Any], float]:
    return lambda v: math.radians(conv(v))


def _vec_deg(n: int) -> Callable[[Any], tuple[float, ...]]:
    return lambda v: tuple(math.radians(x) for x in _vec(n)(v))


def _enum(cls: type[Any]) -> Callable[[Any], Any]:
    def conv(v: Any) -> Any:
        try:
            return cls(v)
        except ValueError:
            allowed = ", ".join(repr(m.value) for m in cls)
            raise ValueError(f"expected one of {allowed}, got {v!r}") from None
    return conv


# ---------------------------------------------------------------------- sections

_TOP_KEYS = frozenset({
    "version", "description", "seed", "duration_s", "start", "vehicle", "env", "noise", "fcu",
    "payload_events", "gripper", "objects", "faults",
})


def _build(path: Path, data: dict[str, Any], origins: dict[str, Path]) -> Scenario:
    top = _Section(data, "", origins, path)
    unknown = sorted(str(k) for k in data if k not in _TOP_KEYS)
    if unknown:
        raise top.error(unknown[0], "unknown key")
    top.get("version", _int)
    description = top.get("description", _str)
    seed = top.get("seed", _int)
    duration_s = top.get("duration_s", _pos)

    start = top.req_section("start")
    p0 = start.get("p_ned_m", _vec(3))
    yaw0 = start.get("yaw_deg", _deg(_num))
    start.finish()

    vehicle = _vehicle(top.req_section("vehicle"))
    env = _env(top.req_section("env"))
    noise = _noise(top.req_section("noise"))
    fcu = _fcu(top)
    events = tuple(_payload_event(s) for s in top.list_of_sections("payload_events"))
    gsec = top.req_section("gripper")
    gripper = _gripper_device(gsec.req_section("device"))
    geometry = _gripper_geometry(gsec.req_section("geometry"))
    gsec.finish()
    objects = tuple(_object(s) for s in top.list_of_sections("objects"))
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        raise top.error("objects", f"object names must be unique: {names}")
    fsec = top.section("faults")
    faults = _faults(fsec) if fsec is not None else FaultParams()
    top.finish()
    return Scenario(
        name=path.stem, path=path, description=description, seed=seed, duration_s=duration_s,
        start_p_ned=_readonly(np.array(p0)), start_yaw_rad=yaw0, vehicle=vehicle, env=env,
        noise=noise,
        fcu=MappingProxyType(fcu), payload_events=events, gripper=gripper,
        gripper_geometry=geometry, objects=objects, faults=faults,
    )


def _readonly(a: FloatArray) -> FloatArray:
    a.flags.writeable = False
    return a


def _vehicle(s: _Section) -> VehicleParams:
    b = s.req_section("battery")
    battery = b.build(
        BatteryParams,
        cells=b.get("cells", _int),
        capacity_mah=b.get("capacity_mah", _pos),
        internal_resistance_ohm=b.get("internal_resistance_ohm", _nonneg),
        initial_remaining=b.get("initial_remaining", _frac),
        idle_current_a=b.get("idle_current_a", _nonneg),
        ocv_soc=b.get("ocv_soc", _numlist),
        ocv_cell_v=b.get("ocv_cell_v", _numlist),
        ideal=b.get("ideal", _bool),
    )
    return s.build(
        VehicleParams,
        mass_kg=s.get("mass_kg", _pos),
        inertia_kg_m2=s.get("inertia_kg_m2", _vec(3, _pos)),
        cog_offset_frd_m=s.get("cog_offset_frd_m", _vec(3)),
        arm_length_m=s.get("arm_length_m", _pos),
        rotor_z_frd_m=s.get("rotor_z_frd_m", _num),
        rotor_radius_m=s.get("rotor_radius_m", _pos),
        max_thrust_per_rotor_n=s.get("max_thrust_per_rotor_n", _pos),
        rotor_thrust_scale=s.get("rotor_thrust_scale", _vec(4, _pos)),
        motor_tau_up_s=s.get("motor_tau_up_s", _pos),
        motor_tau_down_s=s.get("motor_tau_down_s", _pos),
        torque_per_thrust_m=s.get("torque_per_thrust_m", _nonneg),
        drag_frd_n_s_m=s.get("drag_frd_n_s_m", _vec(3, _nonneg)),
        angular_drag_n_m_s_rad=s.get("angular_drag_n_m_s_rad", _nonneg),
        thrust_ref_voltage_v=s.get("thrust_ref_voltage_v", _pos),
        thrust_voltage_exponent=s.get("thrust_voltage_exponent", _nonneg),
        propulsion_efficiency=s.get("propulsion_efficiency", _pos),
        ground_effect=s.get("ground_effect", _bool),
        ground_effect_max_gain=s.get("ground_effect_max_gain", _pos),
        landing_height_m=s.get("landing_height_m", _pos),
        landing_footprint_m=s.get("landing_footprint_m", _vec(2, _pos)),
        battery=battery,
    )


def _env(s: _Section) -> EnvironmentParams:
    w = s.req_section("wind")
    wind = w.build(
        WindParams,
        steady_ned_m_s=w.get("steady_ned_m_s", _vec(3)),
        gust_std_m_s=w.get("gust_std_m_s", _vec(3, _nonneg)),
        gust_time_constant_s=w.get("gust_time_constant_s", _pos),
        update_period_s=w.get("update_period_s", _pos),
    )
    g = s.req_section("ground")
    ground = g.build(
        GroundParams,
        stiffness_n_m=g.get("stiffness_n_m", _pos),
        damping_n_s_m=g.get("damping_n_s_m", _nonneg),
        friction_coeff=g.get("friction_coeff", _nonneg),
        friction_damping_n_s_m=g.get("friction_damping_n_s_m", _nonneg),
    )
    surfaces = tuple(
        ss.build(
            Surface,
            name=ss.get("name", _str),
            center_ne_m=ss.get("center_ne_m", _vec(2)),
            size_m=ss.get("size_m", _vec(2, _pos)),
            height_m=ss.get("height_m", _pos),
        )
        for ss in s.list_of_sections("surfaces")
    )
    return s.build(
        EnvironmentParams,
        gravity_m_s2=s.get("gravity_m_s2", _pos),
        air_density_kg_m3=s.get("air_density_kg_m3", _pos),
        integration_step_s=s.get("integration_step_s", _pos),
        wind=wind,
        ground=ground,
        surfaces=surfaces,
    )


def _noise(s: _Section) -> NoiseParams:
    i = s.req_section("imu")
    imu = i.build(
        ImuNoiseParams,
        accel_noise_std_m_s2=i.get("accel_noise_std_m_s2", _nonneg),
        gyro_noise_std_rad_s=i.get("gyro_noise_std_deg_s", _deg(_nonneg)),
        accel_bias_m_s2=i.get("accel_bias_m_s2", _vec(3)),
        gyro_bias_rad_s=i.get("gyro_bias_deg_s", _vec_deg(3)),
    )
    m = s.req_section("mocap")
    mocap = m.build(
        MocapParams,
        rate_hz=m.get("rate_hz", _pos),
        latency_s=m.get("latency_s", _nonneg),
        pos_noise_std_m=m.get("pos_noise_std_m", _nonneg),
        att_noise_std_rad=m.get("att_noise_std_deg", _deg(_nonneg)),
        pos_bias_ned_m=m.get("pos_bias_ned_m", _vec(3)),
        dropouts=m.get("dropouts", _dropouts),
        freezes=m.get("freezes", _dropouts, ()),  # optional: scenarios before them
        spoofs=m.get("spoofs", _spoofs, ()),
    )
    return s.build(NoiseParams, imu=imu, mocap=mocap,
                   fcu_estimate_errors=s.get("fcu_estimate_errors", _bool, True))


def _dropouts(v: Any) -> tuple[tuple[float, float], ...]:
    if v is None:
        return ()
    if not isinstance(v, list):
        raise ValueError("expected a list of [start_s, end_s] windows")
    out = []
    for w in v:
        a, b = _vec(2, _nonneg)(w)
        if not b > a:
            raise ValueError(f"dropout window {w!r} must end after it starts")
        out.append((a, b))
    return tuple(out)


def _link_faults(v: Any) -> tuple[LinkFault, ...]:
    """[{window: [start_s, end_s], share: 0..1}, ...]."""
    if v is None:
        return ()
    if not isinstance(v, list):
        raise ValueError("expected a list of {window, share} items")
    out = []
    for item in v:
        if not isinstance(item, dict) or set(item) != {"window", "share"}:
            raise ValueError(f"link fault {item!r}: expected a mapping of window and share")
        a, b = _vec(2, _nonneg)(item["window"])
        out.append(LinkFault((a, b), _frac(item["share"])))
    return tuple(out)


def _battery_drops(v: Any) -> tuple[BatteryDrop, ...]:
    """[{at_s: s, remaining: 0..1, over_s: s (optional)}, ...]."""
    if v is None:
        return ()
    if not isinstance(v, list):
        raise ValueError("expected a list of {at_s, remaining} items")
    out = []
    for item in v:
        if not isinstance(item, dict) or not {"at_s", "remaining"} <= set(item) \
                or not set(item) <= {"at_s", "remaining", "over_s"}:
            raise ValueError(f"battery drop {item!r}: expected a mapping of at_s, remaining "
                             "and optionally over_s")
        out.append(BatteryDrop(_nonneg(item["at_s"]), _frac(item["remaining"]),
                               _nonneg(item.get("over_s", 0.0))))
    return tuple(out)


def _faults(s: _Section) -> FaultParams:
    link = s.section("fcu_link")
    loss: tuple[LinkFault, ...] = ()
    corrupt: tuple[LinkFault, ...] = ()
    cut: tuple[tuple[float, float], ...] = ()
    if link is not None:
        loss = link.get("loss", _link_faults, ())
        corrupt = link.get("corrupt", _link_faults, ())
        cut = link.get("cut", _dropouts, ())
        link.finish()
    g = s.section("gripper")
    unplugged = None
    silent: tuple[tuple[float, float], ...] = ()
    if g is not None:
        unplugged = g.get("unplugged_s", _nonneg, None)
        silent = g.get("silent", _dropouts, ())
        g.finish()
    b = s.section("battery")
    drops: tuple[BatteryDrop, ...] = ()
    if b is not None:
        drops = b.get("drops", _battery_drops, ())
        b.finish()
    return s.build(FaultParams, link_loss=loss, link_corrupt=corrupt, link_cut=cut,
                   gripper_unplugged_s=unplugged, gripper_silent=silent,
                   battery_drops=drops)  # fmt: skip


def _spoofs(v: Any) -> tuple[MocapSpoof, ...]:
    """[{window: [start_s, end_s], jump_ned_m: [3], drift_ned_m_s: [3]}, ...]."""
    if v is None:
        return ()
    if not isinstance(v, list):
        raise ValueError("expected a list of {window, jump_ned_m, drift_ned_m_s} items")
    out = []
    for item in v:
        if not isinstance(item, dict) or "window" not in item:
            raise ValueError(f"spoof {item!r}: expected a mapping with a window")
        unknown = set(item) - {"window", "jump_ned_m", "drift_ned_m_s"}
        if unknown:
            raise ValueError(f"spoof: unknown keys {sorted(unknown)}")
        a, b = _vec(2, _nonneg)(item["window"])
        jump = _vec(3)(item.get("jump_ned_m", [0.0, 0.0, 0.0]))
        drift = _vec(3)(item.get("drift_ned_m_s", [0.0, 0.0, 0.0]))
        out.append(MocapSpoof(a, b, jump, drift))  # type: ignore[arg-type]
    return tuple(out)


_PARAM_NAME = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")


def _fcu(top: _Section) -> dict[str, float]:
    raw = top.raw("fcu", {})
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise top.error("fcu", "must be a mapping of PX4 parameter names to numbers")
    out: dict[str, float] = {}
    for k, v in raw.items():
        key = f"fcu.{k}"
        if not isinstance(k, str) or not _PARAM_NAME.match(k):
            raise ScenarioError(top.file_of(key), key, "not a flight-controller parameter name")
        try:
            out[k] = _num(v)
        except ValueError as e:
            raise ScenarioError(top.file_of(key), key, str(e)) from None
    return out


def _payload_event(s: _Section) -> PayloadEvent:
    t_s = s.get("t_s", _nonneg)
    action = s.get("action", _enum(PayloadAction))
    name = s.get("name", _str)
    payload = None
    if action is PayloadAction.ATTACH:
        mass = s.get("mass_kg", _pos)
        offset = s.get("offset_frd_m", _vec(3))
        inertia = s.get("inertia_kg_m2", _vec(3, _nonneg), (0.0, 0.0, 0.0))
        s.finish()
        payload = _construct(s, Payload, name=name, mass_kg=mass, offset_frd_m=offset,
                             inertia_kg_m2=inertia)
    return s.build(PayloadEvent, t_s=t_s, action=action, name=name, payload=payload)


def _construct(s: _Section, cls: Callable[..., T], **kwargs: Any) -> T:
    try:
        return cls(**kwargs)
    except ValueError as e:
        raise ScenarioError(s.file_of(s.key), s.key, str(e)) from None


def _gripper_device(s: _Section) -> GripperParams:
    return s.build(
        GripperParams,
        pwm_rest_us=s.get("pwm_rest_us", _int),
        pwm_open_us=s.get("pwm_open_us", _int),
        pwm_closed_us=s.get("pwm_closed_us", _int),
        pressure_rest_kpa=s.get("pressure_rest_kpa", _num),
        pressure_open_kpa=s.get("pressure_open_kpa", _num),
        pressure_closed_kpa=s.get("pressure_closed_kpa", _num),
        tau_inflate_s=s.get("tau_inflate_s", _pos),
        tau_deflate_s=s.get("tau_deflate_s", _pos),
        settle_band_kpa=s.get("settle_band_kpa", _pos),
        status_rate_hz=s.get("status_rate_hz", _pos),
        pressure_noise_std_kpa=s.get("pressure_noise_std_kpa", _nonneg),
    )


def _gripper_geometry(s: _Section) -> GripperGeometry:
    return s.build(
        GripperGeometry,
        base=s.get("base", _enum(GripperBase)),
        palm_offset_frd_m=s.get("palm_offset_frd_m", _vec(3)),
        finger_length_m=s.get("finger_length_m", _pos),
        finger_angle_rad=s.get("finger_angle_deg", _deg(_nonneg)),
        h_tolerance_m=s.get("h_tolerance_m", _vec(2, _pos)),
        x_tolerance_m=s.get("x_tolerance_m", _pos),
        finger_width_m=s.get("finger_width_m", _nonneg),
        compliance_m=s.get("compliance_m", _nonneg),
        max_tilt_rad=s.get("max_tilt_deg", _deg(_pos)),
        close_threshold_kpa=s.get("close_threshold_kpa", _num),
        release_threshold_kpa=s.get("release_threshold_kpa", _num),
        search_radius_m=s.get("search_radius_m", _pos),
    )


def _object(s: _Section) -> ObjectParams:
    slosh = None
    sl = s.section("slosh")
    if sl is not None:
        slosh = sl.build(
            SloshParams,
            mass_kg=sl.get("mass_kg", _pos),
            frequency_hz=sl.get("frequency_hz", _vec(2, _pos)),
            damping_ratio=sl.get("damping_ratio", _nonneg),
            max_displacement_m=sl.get("max_displacement_m", _vec(2, _pos)),
        )
    return s.build(
        ObjectParams,
        name=s.get("name", _str),
        shape=s.get("shape", _enum(ObjectShape)),
        mass_kg=s.get("mass_kg", _pos),
        size_m=s.get("size_m", _vec(3, _pos)),
        p_ne_m=s.get("p_ne_m", _vec(2)),
        yaw_rad=s.get("yaw_deg", _deg(_num), 0.0),
        com_offset_m=s.get("com_offset_m", _vec(3), (0.0, 0.0, 0.0)),
        grip_quality=s.get("grip_quality", _frac),
        slosh=slosh,
    )
