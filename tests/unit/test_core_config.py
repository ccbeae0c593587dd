"""Core configuration: paper defaults, strict parsing, errors that name the key."""

from __future__ import annotations

import dataclasses
import math

import pytest
import yaml

from sav_offboard.config.control import (
    CoreConfig,
    NmpcConfig,
    ObserverConfig,
    PidConfig,
    VehicleConfig,
)
from sav_offboard.config.reference import ReferenceConfig
from sav_offboard.errors import ConfigError

SECTIONS = [VehicleConfig, ObserverConfig, PidConfig, NmpcConfig, ReferenceConfig]


def test_defaults_are_the_papers():
    n = NmpcConfig()
    assert (n.horizon_steps, n.horizon_s, n.stage_dt_s) == (20, 1.0, 0.05)
    assert n.tilt_max_deg == 45.0 and n.tilt_max_rad == pytest.approx(math.pi / 4)
    assert (n.thrust_acc_min_m_s2, n.thrust_acc_max_m_s2) == (0.0, 20.0)
    assert (n.tau_phi_s, n.tau_theta_s) == (0.152, 0.141)
    assert n.hover_thrust_norm == 0.31 and n.backend == "acados"
    assert len(n.q_diag) == 8 and len(n.q_terminal_diag) == 8 and len(n.r_diag) == 3
    o = ObserverConfig()
    assert (o.dt_s, o.q_p_exp, o.q_v_exp, o.q_d_exp) == (0.01, 2.0, 2.0, (4.2, 4.2, 3.5))
    assert (o.r_p_exp, o.r_v_exp, o.r_a_exp, o.d_limit_m_s2) == (4.0, 4.0, 2.0, None)
    # the clamp is the thrust margin: at the default hover thrust 0.31, 2.2 g of it
    assert o.d_limit_used_m_s2 == pytest.approx(9.80665 / 0.31 - 9.80665)
    assert ObserverConfig(d_limit_m_s2=4.0).d_limit_used_m_s2 == 4.0
    assert (o.p_limit_m, o.v_limit_m_s, o.a_limit_m_s2) == (1000.0, 50.0, 160.0)
    r = ReferenceConfig()
    assert (r.circle_radius_m, r.circle_speed_m_s, r.circle_altitude_m) == (1.8, 2.0, 1.0)
    assert PidConfig().tilt_max_deg == 45.0
    assert VehicleConfig().mass_kg == 1.002


@pytest.mark.parametrize("cls", SECTIONS)
def test_round_trip_through_a_dict(cls):
    cfg = cls()
    assert cls.from_dict(cfg.to_dict()) == cfg
    assert cls.from_dict({}) == cfg
    assert cls.from_dict(None) == cfg


def test_values_are_read_and_converted():
    n = NmpcConfig.from_dict(
        {"horizon_steps": 30, "horizon_s": 2, "backend": "casadi", "r_diag": [1, 2, 3]}
    )
    assert n.horizon_s == 2.0 and isinstance(n.horizon_s, float)
    assert n.r_diag == (1.0, 2.0, 3.0)
    assert n.stage_dt_s == pytest.approx(2.0 / 30)


@pytest.mark.parametrize(
    "cls, d, key, words",
    [
        (NmpcConfig, {"horizon": 20}, "horizon", "unknown key"),
        (NmpcConfig, {"backend": "osqp"}, "backend", "acados"),
        (NmpcConfig, {"horizon_steps": 2.5}, "horizon_steps", "integer"),
        (NmpcConfig, {"horizon_steps": True}, "horizon_steps", "integer"),
        (NmpcConfig, {"q_diag": [1, 2, 3]}, "q_diag", "8 numbers"),
        (NmpcConfig, {"q_diag": [1, 2, 3, 4, 5, 6, 7, "x"]}, "q_diag[7]", "number"),
        (NmpcConfig, {"r_diag": [0, 1, 1]}, "r_diag", "> 0"),
        (NmpcConfig, {"tilt_max_deg": 95}, "tilt_max_deg", "deg"),
        (NmpcConfig, {"thrust_acc_max_m_s2": 5.0}, "thrust_acc_max_m_s2", "g"),
        (ObserverConfig, {"dt_s": "0.01"}, "dt_s", "number"),
        (ObserverConfig, {"dt_s": math.nan}, "dt_s", "(0, 1)"),
        (ObserverConfig, {"q_d_exp": [4.2, 4.2]}, "q_d_exp", "3 numbers"),
        (ObserverConfig, {"d_limit_m_s2": -1}, "d_limit_m_s2", "> 0"),
        (ObserverConfig, {"max_dt_s": 0.001}, "max_dt_s", "dt_s"),
        (PidConfig, {"vel_p_xy": -1}, "vel_p_xy", ">= 0"),
        (PidConfig, {"use_disturbance_ff": 1}, "use_disturbance_ff", "true/false"),
        (VehicleConfig, {"hover_thrust_norm": 1.2}, "hover_thrust_norm", "0.95"),
        (VehicleConfig, {"hover_thrust_source": "param"}, "hover_thrust_source", "fcu"),
        (ReferenceConfig, {"circle_laps": 0}, "circle_laps", "> 0"),
    ],
)
def test_bad_values_name_the_key(cls, d, key, words):
    with pytest.raises(ConfigError) as err:
        cls.from_dict(d, "config.yaml: " + cls.SECTION)
    assert err.value.key == key
    assert err.value.where == "config.yaml: " + cls.SECTION
    assert str(err.value).startswith(f"config.yaml: {cls.SECTION}.{key}: ")
    assert words in err.value.reason
    assert isinstance(err.value, ValueError)


def test_direct_construction_is_validated_too():
    with pytest.raises(ConfigError, match="horizon_s"):
        NmpcConfig(horizon_s=0.0)
    with pytest.raises(ConfigError, match="hover_thrust_norm"):
        dataclasses.replace(ObserverConfig(), hover_thrust_norm=0.0)


def test_sections_are_frozen():
    cfg = NmpcConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.horizon_steps = 10  # type: ignore[misc]


def test_core_config_from_yaml_shares_the_hover_thrust():
    text = """
vehicle:
  hover_thrust_norm: 0.5
  hover_thrust_source: fcu
observer:
  d_limit_m_s2: 3.0
nmpc:
  backend: casadi
  q_diag: [80, 80, 150, 80, 80, 120, 10, 10]
pid:
reference:
  circle_laps: 5
"""
    cfg = CoreConfig.from_dict(yaml.safe_load(text), "config.yaml")
    assert cfg.vehicle.hover_thrust_norm == 0.5
    assert cfg.observer.hover_thrust_norm == 0.5
    assert cfg.pid.hover_thrust_norm == 0.5
    assert cfg.nmpc.hover_thrust_norm == 0.5
    assert cfg.observer.d_limit_m_s2 == 3.0 and cfg.nmpc.backend == "casadi"
    assert cfg.reference.circle_laps == 5.0
    assert CoreConfig.from_dict({}) == CoreConfig()


def test_core_config_errors_name_the_section_and_key():
    with pytest.raises(ConfigError) as err:
        CoreConfig.from_dict({"nmpc": {"backend": "x"}}, "config.yaml")
    assert str(err.value).startswith("config.yaml.nmpc.backend: ")
    with pytest.raises(ConfigError, match="unknown section"):
        CoreConfig.from_dict({"nmcp": {}}, "config.yaml")
    with pytest.raises(ConfigError, match=r"vehicle\.hover_thrust_norm") as err:
        CoreConfig.from_dict({"pid": {"hover_thrust_norm": 0.4}}, "config.yaml")
    assert err.value.where == "config.yaml.pid"
    with pytest.raises(ConfigError, match="mapping") as err:
        CoreConfig.from_dict({"observer": [1, 2]}, "config.yaml")
    assert str(err.value).startswith("config.yaml.observer: expected a mapping")
    with pytest.raises(ConfigError, match="differs"):
        CoreConfig(vehicle=VehicleConfig(hover_thrust_norm=0.5))


def test_observer_noise_formulas():
    o = ObserverConfig(dt_s=0.02, q_d_exp=(3.0, 4.0, 5.0), r_a_exp=3.0)
    assert o.q_diag == pytest.approx([0.02**2 / 2] * 6 + [0.02**3, 0.02**4, 0.02**5])
    assert o.r_diag == pytest.approx([0.02**4] * 6 + [0.02**3 / 3] * 3)
    assert o.hover_acc_m_s2 == pytest.approx(9.80665 / 0.31)


def test_every_bad_value_of_a_section_is_reported_at_once():
    with pytest.raises(ConfigError) as err:
        NmpcConfig.from_dict(
            {"horizon": 20, "backend": "osqp", "horizon_steps": 0, "tau_phi_s": -1}, "nmpc"
        )
    assert str(err.value).splitlines() == [
        "nmpc.horizon: unknown key (known: " + ", ".join(NmpcConfig().to_dict()) + ")",
        "nmpc.horizon_steps: must be in [1, 200]",
        "nmpc.tau_phi_s: must be > 0",
        "nmpc.backend: must be one of acados, casadi",
    ]
    assert err.value.key == "horizon"  # the first
    with pytest.raises(ConfigError) as err:
        ObserverConfig(dt_s=2.0, q_norm_tol=0.9)
    assert [e.key for e in err.value.errors] == ["dt_s", "q_norm_tol", "max_dt_s"]


def test_core_config_reports_every_section_at_once():
    with pytest.raises(ConfigError) as err:
        CoreConfig.from_dict(
            {"nmcp": {}, "nmpc": {"backend": "x"}, "pid": {"hover_thrust_norm": 0.4}}, "c.yaml"
        )
    assert [line.split(":")[0] for line in str(err.value).splitlines()] == [
        "c.yaml.nmcp", "c.yaml.pid.hover_thrust_norm", "c.yaml.nmpc.backend",
    ]


def test_with_hover_thrust_sets_it_everywhere():
    core = CoreConfig().with_hover_thrust(0.5)
    assert core.vehicle.hover_thrust_norm == 0.5
    assert core.observer.hover_thrust_norm == core.pid.hover_thrust_norm == 0.5
    assert core.nmpc.hover_thrust_norm == 0.5
    with pytest.raises(ConfigError, match="hover_thrust_norm"):
        CoreConfig().with_hover_thrust(1.5)


def test_the_vehicles_drag_reaches_the_nmpc_and_the_observer_over_its_mass():
    assert VehicleConfig().drag_frd_n_s_m == (0.0, 0.0, 0.0)  # none: the paper's model
    assert CoreConfig().nmpc.drag_frd_1_s == CoreConfig().observer.drag_frd_1_s == (0, 0, 0)
    cfg = CoreConfig.from_dict({"vehicle": {"mass_kg": 1.25, "drag_frd_n_s_m": [1.0, 1.0, 0.5]}})
    assert cfg.nmpc.drag_frd_1_s == (0.8, 0.8, 0.4)
    assert cfg.observer.drag_frd_1_s == (0.8, 0.8, 0.4)
    with pytest.raises(ConfigError, match=r"set it once, as vehicle\.drag_frd_n_s_m") as err:
        CoreConfig.from_dict({"nmpc": {"drag_frd_1_s": [1.0, 1.0, 1.0]}}, "config.yaml")
    assert err.value.where == "config.yaml.nmpc"
    with pytest.raises(ConfigError, match=r"vehicle\.drag_frd_n_s_m.*>= 0"):
        CoreConfig.from_dict({"vehicle": {"drag_frd_n_s_m": [1.0, -1.0, 1.0]}})
    with pytest.raises(ConfigError, match="drag_frd_n_s_m"):
        CoreConfig.from_dict({"vehicle": {"drag_frd_n_s_m": [1.0, 1.0]}})
    with pytest.raises(ConfigError, match="differs"):
        CoreConfig(vehicle=VehicleConfig(drag_frd_n_s_m=(1.0, 1.0, 1.0)))
