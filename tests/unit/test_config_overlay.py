"""A config overlay (``--overlay FILE``) laid over the daemon's file."""

from __future__ import annotations

from pathlib import Path

import pytest

from sav_offboard.config import ConfigFileError, load_config
from sav_offboard.config.load import default_config_text
from sav_offboard.errors import ConfigError
from sav_offboard.harness.missions import read_overlay


@pytest.fixture
def base(tmp_path: Path) -> Path:
    path = tmp_path / "config.yaml"
    path.write_text(default_config_text())
    return path


def test_an_overlay_sets_its_keys_and_leaves_the_rest(base: Path, tmp_path: Path) -> None:
    over = tmp_path / "vehicle.yaml"
    over.write_text("version: 1\nfcu:\n  hover_thrust: 0.62\n"
                    "control:\n  nmpc: {tau_phi_s: 0.17}\n")
    plain = load_config(base)
    config = load_config(base, [over])
    assert config.fcu.hover_thrust == 0.62
    assert config.control.core.nmpc.tau_phi_s == 0.17
    assert config.control.core.nmpc.tau_theta_s == plain.control.core.nmpc.tau_theta_s
    assert config.fcu.url == plain.fcu.url and config.mission == plain.mission


def test_later_overlays_win(base: Path, tmp_path: Path) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("control:\n  nmpc: {tau_phi_s: 0.17, tau_theta_s: 0.18}\n")
    b.write_text("control:\n  nmpc: {tau_phi_s: 0.2}\n")
    nmpc = load_config(base, [a, b]).control.core.nmpc
    assert (nmpc.tau_phi_s, nmpc.tau_theta_s) == (0.2, 0.18)


def test_a_mistake_in_an_overlay_names_the_overlay_and_its_line(base: Path,
                                                                 tmp_path: Path) -> None:
    over = tmp_path / "vehicle.yaml"
    over.write_text("version: 1\ncontrol:\n  nmpc:\n    tau_phi_s: -1\n    bogus: 2\n")
    with pytest.raises(ConfigFileError) as err:
        load_config(base, [over])
    lines = str(err.value).splitlines()
    assert any(line.startswith(f"{over}:4: control.nmpc.tau_phi_s") for line in lines), lines
    assert any(line.startswith(f"{over}:5: control.nmpc.bogus: unknown key") for line in lines)


def test_the_base_file_keeps_its_own_lines(base: Path, tmp_path: Path) -> None:
    text = base.read_text().replace("rate_hz: 100", "rate_hz: -3")
    base.write_text(text)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "rate_hz: -3" in s)
    over = tmp_path / "vehicle.yaml"
    over.write_text("fcu:\n  hover_thrust: 0.6\n")
    with pytest.raises(ConfigFileError) as err:
        load_config(base, [over])
    assert str(err.value).startswith(f"{base}:{line}: control.rate_hz"), str(err.value)


def test_an_overlay_that_is_not_a_mapping_is_refused(base: Path, tmp_path: Path) -> None:
    over = tmp_path / "list.yaml"
    over.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigFileError, match="an overlay must be a mapping"):
        load_config(base, [over])
    with pytest.raises(ConfigError, match="an overlay must be a mapping"):
        read_overlay(over)
    with pytest.raises(ConfigError, match="cannot read"):
        read_overlay(tmp_path / "missing.yaml")
