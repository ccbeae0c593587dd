"""A spoofer on the mocap network: while the daemon flies a hover in the lock-step SITL, a
second sender throws ATT_POS_MOCAP 2 m off at 200 Hz at the daemon's mocap port. With the
allow-lists set, every spoofed pose is dropped and counted as foreign; without them the
gate rejects each as a jump and the vehicle stays within 10 cm of its hover reference.

And the bridge itself spoofed or stuck, as the fault campaign makes it (the simulator's
mocap source: a 0.5 m jump and a 0.2 m/s drift for 3 s in the hover, a frozen pose in the
take-off): the gate rejects them by their innovation against the FCU's IMU, none is
forwarded to the FCU, and by the simulator's truth the vehicle moves at most 10 cm
horizontally in the spoof's 3 s; the frozen take-off ends on the floor, never climbing
away."""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sav_offboard.experiments.faults import HOVER_PHASE_START_S, MISSION, scenario_yaml
from sav_offboard.links.mavlink import mavlink
from sav_offboard.logs.flightlog import read_controller_log
from tests.integration.conftest import (
    FLIGHT_TIMEOUT_S,
    Bench,
    NotifyListener,
    cli,
    flight_dir,
    read_summary,
    status_is,
)

pytestmark = pytest.mark.integration

BRIDGE_IDS = (1, 197)  # the SITL's mocap source
SPOOF_P_NED_M = (2.0, 0.0, -1.0)  # 2 m north of the packaged mission's hover point
NAN_COV = [math.nan] + [0.0] * 20


@contextmanager
def _spoofer(port: int, ids: tuple[int, int], address: str, p_ned: tuple[float, float, float],
             sent: list[int]) -> Iterator[None]:  # fmt: skip
    """ATT_POS_MOCAP at ``p_ned`` to 127.0.0.1:``port`` at 200 Hz from ``address`` as
    ``ids``, its own monotonic stamps, 0.5 mm of noise as a live tracker has (so they are
    not frozen); ``sent[0]`` counts them."""
    rng = np.random.default_rng(11)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((address, 0))
    enc = mavlink.MAVLink(None, srcSystem=ids[0], srcComponent=ids[1])
    stop = threading.Event()

    def run() -> None:
        while not stop.is_set():
            t_us = int(time.monotonic() * 1e6)
            x, y, z = np.asarray(p_ned) + rng.normal(0.0, 0.0005, 3)
            msg = enc.att_pos_mocap_encode(t_us, [1.0, 0.0, 0.0, 0.0], x, y, z, NAN_COV)
            sock.sendto(msg.pack(enc), ("127.0.0.1", port))
            sent[0] += 1
            time.sleep(0.005)

    thread = threading.Thread(target=run, name="spoofer", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(2.0)
        sock.close()


def _fly_spoofed(
    b: Bench, notify: NotifyListener, spoofers: list[tuple[tuple[int, int], str]]
) -> tuple[dict[str, Any], int]:
    """Fly ``b`` with the spoofers (ids, address) on from the hover to the landing; the
    summary and how many spoofed poses were sent."""
    b.start_sitl()
    b.start_daemon(env=notify.env())
    assert b.daemon is not None
    assert notify.wait_for(status_is("hovering"), 90.0, alive=b.daemon), b.sitl_log()
    sent = [0]
    with ExitStack() as stack:
        for ids, address in spoofers:
            stack.enter_context(_spoofer(b.ports["mocap"], ids, address, SPOOF_P_NED_M, sent))
        assert notify.wait_for(status_is("landing"), 90.0, alive=b.daemon)
    return b.wait_daemon(), sent[0]


def _hover_error_m(logs: Path) -> float:
    """The largest horizontal distance from the reference during the hover, m."""
    log = read_controller_log(flight_dir(logs))
    hover = log["mission_state"] == "HOVER"
    assert hover.sum() > 100
    d_n = log["p_n_m"][hover] - log["ref_p_n_m"][hover]
    d_e = log["p_e_m"][hover] - log["ref_p_e_m"][hover]
    return float(np.max(np.hypot(d_n, d_e)))


def test_with_the_allow_lists_every_spoofed_pose_is_dropped_and_counted(
    bench: Callable[..., Bench], notify: NotifyListener
) -> None:
    b = bench("hover", {"mission.hover.duration_s": 5.0, "mocap.allow_senders": ["127.0.0.1"],
                        "mocap.allow_ids": [list(BRIDGE_IDS)]})  # fmt: skip
    # one with the bridge's ids from another address, one from the bridge's address
    s, sent = _fly_spoofed(b, notify, [(BRIDGE_IDS, "127.0.0.2"), ((1, 42), "127.0.0.1")])
    assert s["_exit"] == 0, s["_output"]
    assert s["final_state"] == "DONE" and s["failsafes"] == []
    mocap = s["link"]["mocap"]
    assert sent > 100
    assert mocap["foreign"] == sent, (mocap, sent)
    assert mocap["rejected"] == 0
    assert _hover_error_m(b.logs) < 0.10


def test_without_the_allow_lists_the_gate_keeps_the_vehicle_within_10_cm(
    bench: Callable[..., Bench], notify: NotifyListener
) -> None:
    b = bench("hover", {"mission.hover.duration_s": 5.0})
    s, sent = _fly_spoofed(b, notify, [((1, 42), "127.0.0.1")])
    assert s["_exit"] == 0, s["_output"]
    assert s["final_state"] == "DONE" and s["failsafes"] == []
    mocap = s["link"]["mocap"]
    assert sent > 50
    assert mocap["foreign"] == 0
    # each one a jump (with noise: never frozen), or off the IMU's prediction: none taken
    assert mocap["rejected"] == mocap["rejected_jump"] + mocap["rejected_innovation"] == sent, \
        (mocap, sent)
    assert _hover_error_m(b.logs) < 0.10


def _fly_fault(tmp_path: Path, fault: str, start_s: float) -> tuple[dict[str, Any],
                                                                     np.ndarray]:  # fmt: skip
    """Fly the fault campaign's hover with ``fault`` from ``start_s`` (sim time, s), seeded;
    the daemon's summary and the simulator's true track (rows [t_s, n, e, d], m NED)."""
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(scenario_yaml(fault, start_s))
    summary, result = tmp_path / "summary.json", tmp_path / "sitl-result.json"
    env = {**os.environ, "SAV_SITL_RESULT_JSON": str(result), "TMPDIR": str(tmp_path)}
    cmd = cli("--sitl", "--fast", "--scenario", str(scenario), "--mission", MISSION,
              "--seed", "3", "--summary-json", str(summary), "--log-dir", str(tmp_path / "logs"))
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=FLIGHT_TIMEOUT_S,
                          check=False, env=env)  # fmt: skip
    s = read_summary(summary, proc.stdout + proc.stderr, proc.returncode)
    assert result.exists(), s["_output"]
    track = np.asarray(json.loads(result.read_text())["vehicle"]["track"], dtype=float)
    return s, track


def _motion_m(track: np.ndarray, a_s: float, b_s: float) -> float:
    """The truth's largest horizontal distance in [a_s, b_s] from where it was at a_s, m."""
    inside = (track[:, 0] >= a_s) & (track[:, 0] <= b_s)
    ne = track[inside, 1:3]
    return float(np.max(np.hypot(*(ne - ne[0]).T)))


@pytest.mark.parametrize("fault", ["mocap-jump-0.5m", "mocap-drift-0.2m/s"])
def test_a_spoofed_bridge_moves_the_hovering_vehicle_at_most_10_cm(tmp_path: Path,
                                                                   fault: str) -> None:
    start_s = HOVER_PHASE_START_S["tracking"]  # the campaign's hover: 16.5-24.5 s
    s, track = _fly_fault(tmp_path, fault, start_s)
    assert s["_exit"] == 0, s["_output"]
    mocap = s["link"]["mocap"]
    assert mocap["rejected_innovation"] > 100, mocap  # most of the 3 s at 120 Hz
    assert _motion_m(track, start_s, start_s + 3.0) <= 0.10
    assert s["final_state"] == "DONE"
    assert track[-1, 3] - track[0, 3] > -0.05  # on the floor at the end


def test_a_frozen_bridge_in_the_take_off_ends_on_the_floor(tmp_path: Path) -> None:
    start_s = HOVER_PHASE_START_S["takeoff"]  # in the take-off's climb: 8.7-16.5 s
    s, track = _fly_fault(tmp_path, "mocap-frozen", start_s)
    assert s["_exit"] == 0, s["_output"]
    assert s["link"]["mocap"]["rejected"] > 100
    assert "MOCAP_LOST" in s["failsafes"]
    height_m = track[0, 3] - track[:, 3]
    assert float(np.max(height_m)) < 1.3  # the take-off's 1 m, not climbing away
    assert height_m[-1] < 0.05 and s["final_state"] == "DONE"
