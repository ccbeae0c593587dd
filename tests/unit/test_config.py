"""The daemon's YAML configuration: the packaged default, and clear errors for bad files."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from sav_offboard.config import (
    ConfigFileError,
    load_config,
    load_default_config,
    parse_yaml,
)
from sav_offboard.config.control import ControllerKind
from sav_offboard.config.links import Autopilot
from sav_offboard.config.mission import MissionKind
from sav_offboard.errors import ConfigError


def test_packaged_default_loads_and_is_the_sitl_setup() -> None:
    cfg = load_default_config()
    assert cfg.version == 1
    assert cfg.fcu.url == "udpin:0.0.0.0:14540" and cfg.fcu.hover_thrust_from_fcu
    assert cfg.fcu.autopilot is Autopilot.AUTO
    assert cfg.control.controller is ControllerKind.DOMPC
    assert cfg.mission.kind is MissionKind.HOVER  # the SITL's default scenario hovers
    assert cfg.mission.grasp.object_ne_m == (1.5, 0.0)  # ready for its grasp-* scenarios
    assert cfg.mission.grasp.hold_s >= 5.0
    assert cfg.gripper.pwm.closed_us == 1600 and cfg.mission.gripper_pwm == cfg.gripper.pwm
    # one rate and one hover thrust, copied where they are needed
    core = cfg.control.core
    assert core.observer.dt_s == core.nmpc.dt_s == core.pid.dt_s == 0.01
    assert core.observer.hover_thrust_norm == core.nmpc.hover_thrust_norm == 0.31
    assert core.vehicle.hover_thrust_source == "fcu"
    assert core.reference is cfg.mission.reference
    assert cfg.mission.failsafe.mocap_stale_s == cfg.mocap.stale_s == 0.5


def test_packaged_default_spells_out_the_built_in_defaults() -> None:
    # the packaged file documents every default: a file with only the version is the same
    packaged = load_default_config()
    minimal = parse_yaml("version: 1\n", "minimal.yaml")
    assert dataclasses.replace(minimal, source=packaged.source) == packaged


def test_load_config_from_a_file(tmp_path: Path) -> None:
    path = tmp_path / "config.yaml"
    path.write_text(
        "version: 1\n"
        "fcu: {url: 'serial:/dev/ttyS1:921600', hover_thrust: 0.45, autopilot: px4}\n"
        "control: {controller: pid, rate_hz: 50, nmpc: {tilt_max_deg: 30}}\n"
        "mission:\n"
        "  kind: hover\n"
        "  reference: {yaw_deg: 90}\n"
        "  failsafe: {mocap_recover_s: 5e-1}\n"
        "  return_to: {ne_m: [0.5, -0.5]}\n"
        "log: {dir: /var/log/sav-offboard, enabled: false}\n"
    )
    cfg = load_config(path)
    assert cfg.source == str(path)
    assert cfg.fcu.pymavlink_url == "/dev/ttyS1,921600"
    assert cfg.fcu.autopilot is Autopilot.PX4 and not cfg.fcu.hover_thrust_from_fcu
    core = cfg.control.core
    assert core.vehicle.hover_thrust_norm == core.pid.hover_thrust_norm == 0.45
    assert core.vehicle.hover_thrust_source == "config"
    assert core.observer.dt_s == core.pid.dt_s == cfg.control.dt_s == 0.02
    assert core.nmpc.tilt_max_rad == pytest.approx(math.radians(30.0))  # degrees in the file
    assert cfg.mission.reference.yaw_rad == pytest.approx(math.pi / 2)
    assert cfg.mission.failsafe.mocap_recover_s == 0.5  # 5e-1 is a number, as in YAML 1.2
    assert cfg.mission.return_to.ne_m == (0.5, -0.5)
    assert cfg.log.dir == Path("/var/log/sav-offboard") and not cfg.log.enabled


BAD = [
    # (yaml after 'version: 1', key path in the message, part of the reason)
    ("fcuu: {}", "fcuu", "unknown section"),
    ("mission: {grasp: {hold: 6}}", "mission.grasp.hold", "unknown key"),
    ("mission: {grasp: {hold_s: five}}", "mission.grasp.hold_s", "expected a number"),
    ("mission: {grasp: {hold_s: 2}}", "mission.grasp.hold_s", "must be >= 5 s"),
    ("mission: {grasp: {hold_s: .nan}}", "mission.grasp.hold_s", "finite"),
    ("mission: {hover: {duration_s: yes}}", "mission.hover.duration_s", "got True"),
    ("mission: {grasp: {object_ne_m: [1.0]}}", "mission.grasp.object_ne_m", "expected 2"),
    ("mission: {grasp: {grasp_altitude_m: 1.5}}", "mission.grasp.grasp_altitude_m",
     "below approach_altitude_m"),
    ("mission: {kind: dance}", "mission.kind", "one of grasp, hover, trajectory"),
    ("mission: {trajectory: {shape: square}}", "mission.trajectory.shape", "circle"),
    ("mission: {land: {speed_m_s: -0.3}}", "mission.land.speed_m_s", "> 0"),
    ("mission: {reference: {circle_radius_m: 0}}", "mission.reference.circle_radius_m",
     "must be > 0"),
    ("mission: {failsafe: {mocap_stale_s: 1}}", "mission.failsafe.mocap_stale_s",
     "mocap.stale_s"),
    ("mission: {gripper_pwm: {}}", "mission.gripper_pwm", "unknown key"),
    ("mission: {return_to: {ne_m: [1, two]}}", "mission.return_to.ne_m[1]", "expected a number"),
    ("fcu: {url: 'udpin:0.0.0.0'}", "fcu.url", "port in 1..65535"),
    ("fcu: {url: 'serial:/dev/ttyS1'}", "fcu.url", "serial:<device path>:<baud>"),
    ("fcu: {url: 'http://x:1'}", "fcu.url", "scheme one of"),
    ("fcu: {hover_thrust: 1.2}", "fcu.hover_thrust", "[0.05, 0.95]"),
    ("fcu: {hover_thrust: auto}", "fcu.hover_thrust", "from_fcu"),
    ("fcu: {hover_thrust: true}", "fcu.hover_thrust", "expected a number or a string"),
    ("fcu: {sysid: 0}", "fcu.sysid", "1..255"),
    ("fcu: {autopilot: inav}", "fcu.autopilot", "auto, px4, ardupilot"),
    ("fcu: 3", "fcu", "expected a mapping"),
    ("mocap: {stale_s: 0}", "mocap.stale_s", "> 0"),
    ("gripper: {pwm: {closed_us: 1200}}", "gripper.pwm.closed_us", "must differ"),
    ("gripper: {port: ttyUSB0}", "gripper.port", "absolute"),
    ("control: {controller: mpc}", "control.controller", "dompc, nmpc, pid"),
    ("control: {rate_hz: 1000}", "control.rate_hz", "[10, 500]"),
    ("control: {nmpc: {backend: osqp}}", "control.nmpc.backend", "acados, casadi"),
    ("control: {nmpc: {dt_s: 0.02}}", "control.nmpc.dt_s", "control.rate_hz"),
    ("control: {observer: {hover_thrust_norm: 0.4}}", "control.observer.hover_thrust_norm",
     "fcu.hover_thrust"),
    ("control: {vehicle: {hover_thrust_norm: 0.4}}", "control.vehicle.hover_thrust_norm",
     "fcu.hover_thrust"),
    ("control: {observer: {q_d_exp: [4.2, 4.2]}}", "control.observer.q_d_exp", "expected 3"),
    ("control: {pid: {tilt_max_deg: 95}}", "control.pid.tilt_max_deg", "(0, 90)"),
    ("control: {core: {}}", "control.core", "unknown key"),
    ("log: {dir: 7}", "log.dir", "expected a path"),
]


@pytest.mark.parametrize(("body", "key_path", "reason"), BAD)
def test_bad_value_names_file_key_and_reason(
    tmp_path: Path, body: str, key_path: str, reason: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("version: 1\n" + body + "\n")
    with pytest.raises(ConfigFileError) as info:
        load_config(path)
    exc = info.value
    assert exc.file == str(path) and exc.key_path == key_path and exc.line == 2
    assert reason in exc.reason
    assert str(exc).startswith(f"{path}:2: {key_path}: ")
    assert len(exc.problems) == 1, str(exc)
    assert isinstance(exc, ConfigError) and isinstance(exc, ValueError)


@pytest.mark.parametrize(
    ("text", "line", "key_path", "reason"),
    [
        ("fcu: {}\n", 1, "version", "missing"),
        ("version: 2\n", 1, "version", "reads version 1"),
        ("- version: 1\n", 1, "(top level)", "expected a mapping"),
        ("version: 1\nfcu: {sysid: 1, sysid: 2}\n", 2, "fcu.sysid", "duplicate key"),
        ("version: 1\nfcu: [\n", 3, "", "not valid YAML"),
    ],
)
def test_bad_file_structure(text: str, line: int, key_path: str, reason: str) -> None:
    with pytest.raises(ConfigFileError) as info:
        parse_yaml(text, "f.yaml")
    assert info.value.key_path == key_path and reason in info.value.reason
    assert info.value.line == line
    assert str(info.value).startswith(f"f.yaml:{line}: ")


def test_duplicate_key_in_nested_section_names_both_lines() -> None:
    text = "version: 1\nmission:\n  grasp:\n    hold_s: 6\n    hold_s: 7\n"
    with pytest.raises(ConfigFileError, match="first on line 4, again on line 5"):
        parse_yaml(text, "f.yaml")


def test_every_mistake_in_a_file_is_reported_at_once(tmp_path: Path) -> None:
    path = tmp_path / "three.yaml"
    path.write_text(
        "version: 1\n"
        "fcu:\n"
        "  sysid: 0\n"
        "control:\n"
        "  rate_hz: fast\n"
        "mission:\n"
        "  grasp:\n"
        "    hold_s: 2\n"
    )
    with pytest.raises(ConfigFileError) as info:
        load_config(path)
    exc = info.value
    assert [(p.line, p.key_path) for p in exc.problems] == [
        (3, "fcu.sysid"), (5, "control.rate_hz"), (8, "mission.grasp.hold_s"),
    ]
    assert str(exc).splitlines() == [
        f"{path}:3: fcu.sysid: must be a MAVLink system id 1..255",
        f"{path}:5: control.rate_hz: expected a number, got 'fast'",
        f"{path}:8: mission.grasp.hold_s: must be >= 5 s (the gripper needs seconds to inflate)",
    ]
    assert (exc.line, exc.key_path) == (3, "fcu.sysid")  # the first, as for one mistake


def test_mistakes_of_every_kind_are_reported_together_in_file_order() -> None:
    text = (
        "version: 1\n"
        "mission:\n"
        "  grasp: {approach_altitude_m: 0.3, holds: 1}\n"  # rule with an absent key; typo
        "  failsafe: {mocap_stale_s: 1}\n"  # set once, elsewhere
        "fcu: {sysid: 1, sysid: 300}\n"  # repeated, and the kept value is out of range
        "control: {nmpc: {q_diag: [1, 2, x]}, vehicle: {hover_thrust_norm: 0.4}}\n"
        "fcuu: {}\n"
    )
    with pytest.raises(ConfigFileError) as info:
        parse_yaml(text, "f.yaml")
    problems = [(p.line, p.key_path) for p in info.value.problems]
    assert problems == [
        (3, "mission.grasp.holds"),
        (3, "mission.grasp.grasp_altitude_m"),
        (4, "mission.failsafe.mocap_stale_s"),
        (5, "fcu.sysid"),
        (5, "fcu.sysid"),
        (6, "control.vehicle.hover_thrust_norm"),
        (6, "control.nmpc.q_diag[2]"),
        (7, "fcuu"),
    ], str(info.value)
    lines = str(info.value).splitlines()
    assert len(lines) == len(problems)
    assert all(line.startswith("f.yaml:") for line in lines)
    assert "duplicate key (first on line 5, again on line 5)" in str(info.value)


def test_hover_thrust_set_twice_has_one_message() -> None:
    text = (
        "version: 1\n"
        "control:\n"
        "  vehicle: {hover_thrust_norm: 0.4}\n"
        "  observer: {hover_thrust_norm: 0.4}\n"
        "  nmpc: {hover_thrust_norm: 0.4}\n"
        "  pid: {hover_thrust_norm: 0.4}\n"
    )
    with pytest.raises(ConfigFileError) as info:
        parse_yaml(text, "f.yaml")
    reasons = {p.reason for p in info.value.problems}
    assert reasons == {"set it once, as fcu.hover_thrust"}
    assert len(info.value.problems) == 4


def test_parsed_data_without_lines_reports_every_mistake() -> None:
    from sav_offboard.config import parse_config

    with pytest.raises(ConfigFileError) as info:
        parse_config({"version": 1, "mocap": {"stale_s": 0}, "log": {"dir": 7}}, "<sitl>")
    assert str(info.value).splitlines() == [
        "<sitl>: mocap.stale_s: must be > 0",
        "<sitl>: log.dir: expected a path, got 7",
    ]
    assert info.value.line is None


def test_unreadable_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigFileError, match="cannot read"):
        load_config(tmp_path / "absent.yaml")


def _documented_keys() -> dict[str, set[str]]:
    doc = (Path(__file__).parents[2] / "docs" / "config.md").read_text()
    keys: dict[str, set[str]] = {}
    section = ""
    for line in doc.splitlines():
        if line.startswith("### `"):
            section = line.split("`")[1]
            keys[section] = set()
        elif section and line.startswith("| `"):
            keys[section].add(line.split("`")[1])
    return keys


def test_every_key_is_documented() -> None:
    from sav_offboard.config import control as core
    from sav_offboard.config import mission as mt
    from sav_offboard.config.control import ControlConfig
    from sav_offboard.config.daemon import LogConfig
    from sav_offboard.config.links import (
        FcuConfig,
        GripperConfig,
        GripperPwmConfig,
        MocapConfig,
        SigningConfig,
    )
    from sav_offboard.config.reference import ReferenceConfig

    sections: dict[str, tuple[type, tuple[str, ...]]] = {
        "fcu": (FcuConfig, ()), "mocap": (MocapConfig, ()), "gripper": (GripperConfig, ()),
        "fcu.signing": (SigningConfig, ()), "mocap.signing": (SigningConfig, ()),
        "gripper.pwm": (GripperPwmConfig, ()), "control": (ControlConfig, ()),
        "control.vehicle": (core.VehicleConfig, ("hover_thrust_norm", "hover_thrust_source")),
        "control.observer": (core.ObserverConfig, ("hover_thrust_norm", "dt_s",
                                                    "drag_frd_1_s")),
        "control.nmpc": (core.NmpcConfig, ("hover_thrust_norm", "dt_s", "drag_frd_1_s")),
        "control.pid": (core.PidConfig, ("hover_thrust_norm", "dt_s")),
        "mission": (mt.MissionConfig, ()), "mission.reference": (ReferenceConfig, ()),
        "log": (LogConfig, ()),
    }
    for name in ("tolerance", "preflight", "arming", "takeoff", "hover", "trajectory",
                 "grasp", "return_to", "land", "disarm", "failsafe"):
        cls = type(getattr(mt.MissionConfig(), name))
        sections[f"mission.{name}"] = (cls, ("mocap_stale_s",))
    documented = _documented_keys()
    assert set(documented) == set(sections)
    for path, (cls, skip) in sections.items():
        instance = cls()
        expected = {
            f.name for f in dataclasses.fields(cls)
            if f.name not in skip and not dataclasses.is_dataclass(getattr(instance, f.name))
        }
        assert documented[path] == expected, path


def test_every_section_round_trips_through_plain_data() -> None:
    from sav_offboard.config.control import ControlConfig
    from sav_offboard.config.daemon import LogConfig
    from sav_offboard.config.links import FcuConfig, GripperConfig, MocapConfig
    from sav_offboard.config.mission import MissionConfig

    cfg = load_default_config()
    for section in (cfg.fcu, cfg.mocap, cfg.gripper, cfg.mission, cfg.log):
        assert type(section).from_dict(section.to_dict()) == section
    assert ControlConfig.from_dict({"controller": "pid"}).controller is ControllerKind.PID
    for cls in (FcuConfig, MocapConfig, GripperConfig, MissionConfig, LogConfig):
        assert cls.from_dict(None) == cls()
