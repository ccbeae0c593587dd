"""The signalled fault trials' pure parts: the sd_notify status read, the restart's
command line and config, the phases' states."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from sav_offboard.experiments.faults import GRASP_PHASE_START_S
from sav_offboard.experiments.signals import (
    PHASE_STATES,
    RESTART_CONFIG,
    _restart_command,
    _statuses,
)
from sav_offboard.mission.types import MissionState


def test_statuses_are_read_from_notify_datagrams() -> None:
    assert _statuses(b"WATCHDOG=1") == []
    assert _statuses(b"READY=1\nSTATUS=taking off") == ["taking off"]


def test_every_grasp_phase_starts_with_a_mission_state() -> None:
    assert set(PHASE_STATES) == set(GRASP_PHASE_START_S)
    texts = {s.value for s in MissionState}
    assert set(PHASE_STATES.values()) <= texts


def test_the_restart_runs_the_killed_daemons_config_with_its_logs_apart(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError, match="killed daemon's config"):
        _restart_command(tmp_path)
    work = tmp_path / "sav-sitl-abc"
    work.mkdir()
    (work / "daemon-config.yaml").write_text(yaml.safe_dump({"log": {"dir": "/x"}, "a": 1}))
    cmd = _restart_command(tmp_path)
    assert cmd[cmd.index("--config") + 1] == str(tmp_path / RESTART_CONFIG) and "--fast" in cmd
    data = yaml.safe_load((tmp_path / RESTART_CONFIG).read_text())
    assert data == {"log": {"dir": str(tmp_path / "logs-restart")}, "a": 1}
