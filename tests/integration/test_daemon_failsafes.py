"""The daemon's failsafes, each produced for real in a SITL flight.

Every test flies the product's own command lines in subprocesses, lock-step: mocap that
drops out (the simulator's mocap model), a cut FCU link (a UDP relay on the link), a
controller that really fails (acados returning a QP failure), SIGTERM, systemd's notify
protocol on a real unix socket, and garbage datagrams thrown at the daemon's FCU port.
Outcomes are checked in the summary JSON, in the flight log (controller.csv) and, where
the flight controller acts on its own, on the simulator's ground-station link.
"""

from __future__ import annotations

import math
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from pymavlink.dialects.v10 import common as mav1
from pymavlink.dialects.v20 import common as mav2

from sav_offboard.frames import GRAVITY_M_S2
from sav_offboard.links.mavlink import mavlink
from sav_offboard.logs.flightlog import read_controller_log
from tests.integration.conftest import (
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    PX4_SUB_LAND,
    Bench,
    GcsMonitor,
    NotifyListener,
    cli,
    flight_dir,
    read_summary,
    status_is,
)
from tests.lossy_relay import LossyRelay

pytestmark = pytest.mark.integration

Log = dict[str, npt.NDArray[Any]]
Fly = Callable[..., dict[str, Any]]

HOVER_ALTITUDE_M = 1.0  # mission.takeoff.altitude_m of the packaged config
MOCAP_STALE_S = 0.5  # mocap.stale_s
MOCAP_HOLD_S = 2.0  # mission.failsafe.mocap_hold_s
MOCAP_RECOVER_S = 0.5  # mission.failsafe.mocap_recover_s
SOLVER_FAIL_MAX_S = 0.5  # mission.failsafe.solver_fail_max_s
DROPOUT_START_S = 19.0  # noise.mocap.dropouts of hover-mocap-dropout / hover-mocap-loss
DROPOUT_END_S = 20.0  # hover-mocap-dropout only
LAND_SPEED_M_S = 0.3  # mission.land.speed_m_s


def _spans(log: Log) -> list[tuple[str, float, float]]:
    """The mission states of a flight log as (state, first t_s, last t_s), in order."""
    out: list[tuple[str, float, float]] = []
    for t, state in zip(log["t_s"], log["mission_state"], strict=True):
        if out and out[-1][0] == state:
            out[-1] = (state, out[-1][1], float(t))
        else:
            out.append((str(state), float(t), float(t)))
    return out


def _span(log: Log, state: str, nth: int = 0) -> tuple[float, float]:
    matches = [(a, b) for s, a, b in _spans(log) if s == state]
    assert len(matches) > nth, f"no {state} #{nth} in {_spans(log)}"
    return matches[nth]


def _raised(log: Log) -> list[tuple[float, str]]:
    """(t_s, name) of the rows whose failsafe column is set: the steps they were raised."""
    return [(float(t), str(f)) for t, f in zip(log["t_s"], log["failsafe"], strict=True) if f]


def _between(log: Log, t0: float, t1: float) -> npt.NDArray[np.bool_]:
    return (log["t_s"] >= t0) & (log["t_s"] <= t1)


def _assert_flew_safely_and_landed(log: Log) -> None:
    """From take-off's end to the landing: never low, never fast down, down at the end.

    Positions are the estimate the controller flew on (mocap, or the FCU's own while
    mocap was lost); velocities are the FCU's."""
    _, airborne_from = _span(log, "TAKEOFF")
    land_from, land_to = _span(log, "LAND")
    air = _between(log, airborne_from, land_from)
    # no sag on the way: within 0.15 m of the hover altitude until the landing begins
    assert np.all(np.abs(log["p_d_m"][air] + HOVER_ALTITUDE_M) < 0.15), "altitude left the band"
    land = _between(log, land_from, land_to)
    v_down = log["v_d_m_s"][land]
    assert v_down.max() < 2 * LAND_SPEED_M_S, f"descended at {v_down.max():.2f} m/s"
    near_floor = land & (log["p_d_m"] > -0.15)
    assert near_floor.any(), "never came near the floor"
    strike = log["v_d_m_s"][near_floor].max()
    assert strike < 0.5, f"met the floor at {strike:.2f} m/s"
    # on the floor (z = 0 at the CoG of the vehicle standing on it), at rest at the end
    # (the drop to idle thrust on touchdown settles it on its fingertips for a moment)
    after = log["t_s"] >= land_to
    assert np.all(np.abs(log["p_d_m"][after]) < 0.1)
    # at rest by the position (the FCU's velocity on the ground is as noisy as a real
    # PX4's: 0.1-0.2 m/s)
    last_s = log["t_s"] >= log["t_s"][-1] - 1.0
    assert np.ptp(log["p_d_m"][last_s]) < 0.02


# --- mocap dropouts -------------------------------------------------------------------


def test_short_mocap_dropout_holds_on_the_fcu_estimate_then_resumes(
    tmp_path: Path, fly: Fly
) -> None:
    s = fly("hover-mocap-dropout")
    assert s["_exit"] == 0, s["_output"]
    assert s["final_state"] == "DONE"
    assert s["failsafes"] == ["MOCAP_LOST"]
    assert s["states"] == [
        "PREFLIGHT", "ARMING", "TAKEOFF", "HOVER", "HOLD", "HOVER", "LAND", "TOUCHDOWN",
        "DISARM", "DONE",
    ]  # fmt: skip
    log = read_controller_log(flight_dir(tmp_path / "logs"))
    hold_from, hold_to = _span(log, "HOLD")
    # the hold starts when the newest sample (taken before the dropout) turns stale ...
    stale_at = DROPOUT_START_S + MOCAP_STALE_S
    assert stale_at - 0.05 < hold_from < stale_at + 0.1
    # ... and ends once mocap has been back for mocap_recover_s, well before mocap_hold_s
    resumed, _ = _span(log, "HOVER", nth=1)
    back_at = DROPOUT_END_S + MOCAP_RECOVER_S
    assert back_at - 0.05 < resumed < back_at + 0.1
    assert hold_to - hold_from < MOCAP_HOLD_S
    hold = _between(log, hold_from, hold_to)
    assert _raised(log) == [(hold_from, "MOCAP_LOST")]  # once, not at every step held
    # the attitude too: the FCU's while mocap is stale, mocap's while it is fresh
    assert set(log["att_source"][_between(log, hold_from, DROPOUT_END_S - 0.01)]) == {"fcu"}
    assert set(log["att_source"][log["mission_state"] == "HOVER"]) == {"mocap"}
    # held in place on the FCU's estimate (live, unlike the last mocap pose, which froze):
    # within 10 cm of where the hold began
    p_hold = np.column_stack([log["p_n_m"], log["p_e_m"], log["p_d_m"]])[hold]
    assert np.all(np.ptp(p_hold, axis=0) > 0)
    assert np.max(np.linalg.norm(p_hold - p_hold[0], axis=1)) < 0.1
    assert np.all(log["status"] == "OK")
    _assert_flew_safely_and_landed(log)


def test_long_mocap_loss_lands_on_the_fcu_estimate_and_disarms(tmp_path: Path, fly: Fly) -> None:
    s = fly("hover-mocap-loss")
    assert s["_exit"] == 0, s["_output"]
    assert s["final_state"] == "DONE"
    assert s["failsafes"] == ["MOCAP_LOST", "MOCAP_TIMEOUT"]
    assert s["states"] == [
        "PREFLIGHT", "ARMING", "TAKEOFF", "HOVER", "HOLD", "LAND", "TOUCHDOWN", "DISARM",
        "DONE",
    ]  # fmt: skip
    log = read_controller_log(flight_dir(tmp_path / "logs"))
    hold_from, _ = _span(log, "HOLD")
    land_from, _ = _span(log, "LAND")
    stale_at = DROPOUT_START_S + MOCAP_STALE_S
    assert stale_at - 0.05 < hold_from < stale_at + 0.1
    assert land_from - hold_from == pytest.approx(MOCAP_HOLD_S, abs=0.05)
    assert _raised(log) == [(hold_from, "MOCAP_LOST"), (land_from, "MOCAP_TIMEOUT")]
    _assert_flew_safely_and_landed(log)
    # mocap never came back: all the daemon got is the 10 s before the dropout (120 Hz,
    # ATT_POS_MOCAP and ODOMETRY each)
    assert 0.95 * DROPOUT_START_S * 240 < s["link"]["mocap"]["received"] <= DROPOUT_START_S * 240


# --- the FCU link cut -----------------------------------------------------------------


def test_fcu_link_cut_mid_hover_the_daemon_aborts_and_the_fcu_lands_by_itself(
    bench: Callable[..., Bench], notify: NotifyListener
) -> None:
    b = bench("hover-offboard-loss")
    with LossyRelay(upstream=("127.0.0.1", b.ports["fcu"]), drop=0.0, seed=1) as relay:
        b.start_sitl(onboard_target_port=relay.port)
        b.start_daemon(env=notify.env())
        assert b.daemon is not None
        assert notify.wait_for(status_is("hovering"), 90.0, alive=b.daemon), b.sitl_log()
        time.sleep(1.0)  # well into the 20 s hover (lock-step runs about 4x real time)
        relay.cut()
        t_cut = time.monotonic()
        s = b.wait_daemon(timeout_s=60.0)
        assert s["_exit"] == 1, s["_output"]  # EXIT_FAILED: the mission did not finish
        assert s["final_state"] == "ABORTED"
        # a silent link is a lost link, not a lost estimate
        assert s["failsafes"] == ["FCU_LINK_LOST"], s["failsafes"]
        assert "HOVER" in s["states"] and s["states"][-1] == "ABORTED"
        assert "Traceback" not in s["_output"]
        assert relay.stats.cut_to_client > 0  # the FCU's telemetry was lost at the cut

        # The FCU, silent offboard computer: COM_OBL_RC_ACT 4 -> AUTO.LAND, then disarm.
        def landed_and_disarmed(g: GcsMonitor) -> bool:
            after = [h for h in g.heartbeats if h[0] > t_cut]
            return bool(after) and not after[-1][3]

        assert b.gcs.wait(landed_and_disarmed, 60.0), (b.gcs.heartbeats[-5:], b.sitl_log())
    before = [h for h in b.gcs.heartbeats if h[0] <= t_cut]
    after = [h for h in b.gcs.heartbeats if h[0] > t_cut]
    assert before[-1][1:] == (PX4_MAIN_OFFBOARD, 0, True), before[-3:]
    modes = [(main, sub) for _, main, sub, armed in after if armed]
    assert (PX4_MAIN_AUTO, PX4_SUB_LAND) in modes, after
    assert modes[-1] == (PX4_MAIN_AUTO, PX4_SUB_LAND)  # held to the end, never offboard again
    assert "Failsafe activated" in b.gcs.texts
    assert "Disarmed by landing" in b.gcs.texts
    assert b.gcs.landed[-1][1] == mavlink.MAV_LANDED_STATE_ON_GROUND
    assert abs(b.gcs.z_ned[-1][1]) < 0.1  # on the floor (FCU estimate)
    assert "mode AUTO.LAND armed FAILSAFE" in b.sitl_log()


# --- a controller that really fails ---------------------------------------------------


def test_controller_failure_gives_the_safe_command_then_the_fcu_lands(
    tmp_path: Path, fly: Fly
) -> None:
    # An inner-loop time constant of 2 ms over the NMPC's 50 ms stages makes its explicit
    # RK4 unstable (|R(-25)| ~ 1e4 per stage): acados' QP (HPIPM) fails on every solve.
    # Nothing is mocked: the safe command, the status and the mission's reaction are the
    # ones a real solver failure produces. It fails at the first solve, at take-off.
    s = fly(
        "hover", "dompc", "-v",
        "--set", "control.nmpc.tau_phi_s=0.002", "--set", "control.nmpc.tau_theta_s=0.002",
    )  # fmt: skip
    assert s["_exit"] == 0, s["_output"]
    assert s["final_state"] == "DONE"
    assert s["failsafes"] == ["SOLVER_FAILED", "SOLVER_FAILED_PERSISTENT"]
    assert s["states"] == ["PREFLIGHT", "ARMING", "TAKEOFF", "LAND", "FCU_LAND", "DONE"]
    assert "acados status 4 (QP solver failed)" in s["_output"]
    assert "Disarmed by landing" in s["_output"]  # the FCU's own landing disarmed it

    log = read_controller_log(flight_dir(tmp_path / "logs"))
    # the controller's steps (the lift-off's thrust ramp before them is no solve)
    tracked = np.isin(log["mission_state"], ["TAKEOFF", "LAND", "FCU_LAND"]) \
        & (log["solve_time_s"] > 0.0)
    assert tracked.sum() > 10
    assert np.all(log["status"][tracked] == "SOLVER_FAILED")
    # the safe command: level, current heading, hover thrust (the FCU's MPC_THR_HOVER)
    assert np.all(log["cmd_roll_rad"][tracked] == 0.0)
    assert np.all(log["cmd_pitch_rad"][tracked] == 0.0)
    assert np.allclose(log["cmd_thrust_norm"][tracked], 0.5, atol=1e-6)
    assert np.allclose(log["cmd_thrust_acc_m_s2"][tracked], GRAVITY_M_S2, atol=1e-5)
    first_fail = float(log["t_s"][tracked][0])
    land_from, _ = _span(log, "LAND")
    fcu_land_from, _ = _span(log, "FCU_LAND")
    assert land_from - first_fail < 0.05  # the very next step
    assert fcu_land_from - first_fail == pytest.approx(SOLVER_FAIL_MAX_S, abs=0.05)
    # never got far from the floor on the safe hover command before the FCU took over
    assert log["p_d_m"].min() > -0.3


# --- SIGTERM ----------------------------------------------------------------------------


def _children(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of the live child processes of ``pid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append((int(entry.name), cmdline))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def test_sigterm_mid_hover_lands_writes_the_summary_and_closes_the_sitl(
    tmp_path: Path, notify: NotifyListener
) -> None:
    summary = tmp_path / "summary.json"
    cmd = cli("--sitl", "--fast", "--scenario", "hover", "--summary-json", str(summary),
              "--log-dir", str(tmp_path / "logs"))  # fmt: skip
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=notify.env()
    )
    try:
        assert notify.wait_for(status_is("hovering"), 90.0, alive=proc)
        sitl = [(pid, c) for pid, c in _children(proc.pid) if "-m sitl" in c]
        assert len(sitl) == 1, _children(proc.pid)
        time.sleep(0.5)  # a little into the 20 s hover
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=60.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, output
    assert "Traceback" not in output
    s = read_summary(summary, output, proc.returncode)
    assert s["final_state"] == "DONE"
    assert s["failsafes"] == ["SHUTDOWN"]
    assert s["states"] == [
        "PREFLIGHT", "ARMING", "TAKEOFF", "HOVER", "LAND", "TOUCHDOWN", "DISARM", "DONE",
    ]  # fmt: skip
    assert s["tracking_steps"] < 1500  # the 20 s hover was cut short
    log = read_controller_log(flight_dir(tmp_path / "logs"))
    land_from, _ = _span(log, "LAND")
    assert _raised(log) == [(land_from, "SHUTDOWN")]
    _assert_flew_safely_and_landed(log)
    deadline = time.monotonic() + 5.0
    while _alive(sitl[0][0]) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(sitl[0][0]), f"the simulator {sitl[0]} outlived the daemon"


# --- systemd notify ----------------------------------------------------------------------


def test_systemd_notify_ready_watchdog_status_and_stopping(
    fly: Fly, notify: NotifyListener
) -> None:
    s = fly("hover", "dompc", "--set", "mission.hover.duration_s=5", env=notify.env())
    assert s["_exit"] == 0, s["_output"]
    assert s["final_state"] == "DONE"
    seen = notify.assignments()
    ready = [t for t, k, v in seen if (k, v) == ("READY", "1")]
    stopping = [t for t, k, v in seen if (k, v) == ("STOPPING", "1")]
    assert len(ready) == 1 and len(stopping) == 1, seen[:5]
    t_ready, t_stopping = ready[0], stopping[0]
    assert t_ready < t_stopping
    assert seen[-1][1:] == ("STOPPING", "1")  # the last word
    # READY once the links are up: with its status, before the mission leaves preflight
    ready_at = next(i for i, (_, k, _) in enumerate(seen) if k == "READY")
    assert seen[ready_at + 1][1:] == ("STATUS", "links up")
    states = [v for _, k, v in seen[:ready_at] if k == "STATUS"]
    assert all(v.startswith("preflight checks") for v in states), states
    # WATCHDOG=1 all through the flight, at least every second of wall time (the unit's
    # WatchdogSec is 2 s); the watchdog runs from READY on
    pings = [t for t, k, v in seen if (k, v) == ("WATCHDOG", "1") and t_ready < t < t_stopping]
    assert len(pings) >= 5
    marks = [t_ready, *pings, t_stopping]
    assert max(np.diff(marks)) <= 1.0, f"watchdog gap {max(np.diff(marks)):.2f} s"
    # STATUS= follows the mission through its states, in order
    order = ["preflight checks", "arming in offboard", "taking off", "hovering", "landing",
             "disarming"]  # fmt: skip
    statuses = notify.statuses()
    firsts = []
    for text in order:
        hits = [i for i, v in enumerate(statuses) if v.startswith(text)]
        assert hits, f"no STATUS {text!r} in {sorted(set(statuses))}"
        firsts.append(hits[0])
    assert firsts == sorted(firsts), statuses


# --- garbage on the FCU port ------------------------------------------------------------


def _garbage(rng: np.random.Generator) -> tuple[str, bytes]:
    """One bad datagram, whole in itself (a frame never spans two datagrams here):
    noise with no MAVLink start byte, or a real frame with a corrupted payload or CRC
    (v2 or v1), or a v2 frame with an unknown incompatibility flag. The frames copy what
    the FCU sends (its ids, LOCAL_POSITION_NED with absurd values), so a parser that let
    one through would fly on it."""
    kind = ["noise", "crc_v2", "crc_v1", "flags_v2"][int(rng.integers(4))]
    if kind == "noise":
        data = rng.integers(0, 256, int(rng.integers(1, 280)), dtype=np.uint8)
        data[(data == 0xFD) | (data == 0xFE)] = 0x55
        return kind, data.tobytes()
    x, y, z = (float(v) for v in rng.uniform(-500.0, 500.0, 3))
    msg_args = (int(rng.integers(1 << 31)), x, y, z, 0.0, 0.0, 0.0)
    if kind == "crc_v1":
        enc1 = mav1.MAVLink(None, srcSystem=1, srcComponent=1)
        frame = bytearray(mav1.MAVLink_local_position_ned_message(*msg_args).pack(enc1))
        header = 6
    else:
        enc2 = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        frame = bytearray(mav2.MAVLink_local_position_ned_message(*msg_args).pack(enc2))
        header = 10
    if kind == "flags_v2":
        frame[2] = 0x02  # not MAVLINK_IFLAG_SIGNED (that would change the frame's length)
    else:
        i = int(rng.integers(header, len(frame)))  # payload or CRC, never the length byte
        frame[i] ^= int(rng.integers(1, 256))
    return kind, bytes(frame)


def test_garbage_on_the_fcu_port_is_dropped_counted_and_the_flight_completes(
    bench: Callable[..., Bench], notify: NotifyListener
) -> None:
    b = bench("hover", {"mission.hover.duration_s": 5.0})
    b.start_sitl()
    b.start_daemon(env=notify.env())
    assert b.daemon is not None
    assert notify.wait_for(lambda k, v: k == "READY", 60.0, alive=b.daemon), b.sitl_log()
    rng = np.random.default_rng(7)
    sent: dict[str, int] = {}
    stop = threading.Event()
    # open until the daemon is done: a peer that vanishes (ICMP port unreachable) is
    # another fault, not this one
    thrower_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def throw() -> None:
        while not stop.is_set():
            kind, data = _garbage(rng)
            thrower_sock.sendto(data, ("127.0.0.1", b.ports["fcu"]))
            sent[kind] = sent.get(kind, 0) + 1
            time.sleep(0.005)

    thrower = threading.Thread(target=throw, name="garbage", daemon=True)
    thrower.start()
    try:
        # from the links' start to the landing: through arming, take-off and the hover
        assert notify.wait_for(status_is("landing"), 90.0, alive=b.daemon)
        stop.set()
        thrower.join(2.0)
        s = b.wait_daemon()
    finally:
        stop.set()
        thrower.join(2.0)
        thrower_sock.close()
    assert s["_exit"] == 0, s["_output"]
    assert s["final_state"] == "DONE"
    assert s["failsafes"] == []
    assert "Traceback" not in s["_output"]
    assert min(sent.values()) > 20 and len(sent) == 4, sent
    fcu = s["link"]["fcu"]
    # each bad datagram is one BAD_DATA: dropped and counted, none taken as a message
    assert fcu["bad_data"] == sum(sent.values()), (fcu, sent)
    assert fcu["read_errors"] == 0
    assert fcu["received"] > 1000 and fcu["sent"] > 1000
    assert math.isfinite(s["rmse_m"]["z"]) and max(s["rmse_m"].values()) < 0.05
