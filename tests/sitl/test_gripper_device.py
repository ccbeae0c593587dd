"""The gripper controller: its pure model, and the same protocol over a real pty pair
reached with pyserial, driven by simulation time."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import serial

from sitl.gripper_device import GripperDevice, GripperModel, GripperParams, GripperState

QUIET = GripperParams(pressure_noise_std_kpa=0.0)


# ---------------------------------------------------------------------- the pure model

@pytest.mark.parametrize(("line", "reply"), [
    ("PWM 1600", "OK 1600"),
    ("PWM 800", "OK 800"),
    ("pwm 1200\r", "OK 1200"),
    ("PWM 1601", "ERR range: 1601 outside 800..1600"),
    ("PWM 799", "ERR range: 799 outside 800..1600"),
    ("PWM -5", "ERR syntax: pulse width '-5' is not a whole number of us"),
    ("PWM 1500.5", "ERR syntax: pulse width '1500.5' is not a whole number of us"),
    ("PWM", "ERR syntax: usage PWM <us>"),
    ("PWM 1200 1300", "ERR syntax: usage PWM <us>"),
    ("INFLATE", "ERR unknown: INFLATE"),
    ("VERSION", "VERSION sav-gripper-sim 1"),
    ("STATUS", "P 0.0 REST"),
    ("PWM \x01", "ERR syntax: not printable ASCII"),
    ("PWM " + "9" * 80, "ERR syntax: line too long"),
])
def test_model_replies(line: str, reply: str) -> None:
    assert GripperModel(QUIET).handle_line(line) == reply


def test_blank_lines_get_no_reply_and_refused_commands_change_nothing() -> None:
    m = GripperModel(QUIET)
    assert m.handle_line("") is None and m.handle_line("  \r") is None
    m.handle_line("PWM 1600")
    m.handle_line("PWM 2000")
    assert m.pwm_us == 1600 and m.target_kpa == pytest.approx(60.0)


def test_pressure_map_of_the_pulse_width() -> None:
    m = GripperModel(QUIET)
    assert m.target_for_pwm(800) == 0.0
    assert m.target_for_pwm(1200) == -20.0
    assert m.target_for_pwm(1600) == 60.0
    assert m.target_for_pwm(1400) == pytest.approx(20.0)


def test_inflation_is_first_order_with_its_time_constant() -> None:
    m = GripperModel(QUIET)
    m.set_pwm(1600)
    tau = QUIET.tau_inflate_s
    for _ in range(130):
        m.step(tau / 130)
    assert m.pressure_kpa == pytest.approx(60.0 * (1.0 - math.exp(-1.0)), rel=1e-9)
    assert m.state is GripperState.INFLATING
    m.step(5 * tau)
    assert m.state is GripperState.CLOSED
    m.set_pwm(1200)
    p0 = m.pressure_kpa
    m.step(QUIET.tau_deflate_s)
    assert m.pressure_kpa == pytest.approx(-20.0 + (p0 + 20.0) * math.exp(-1.0), rel=1e-9)
    assert m.state is GripperState.DEFLATING
    m.step(10.0)
    assert m.state is GripperState.OPEN
    m.set_pwm(1400)
    m.step(10.0)
    assert m.state is GripperState.PARTIAL
    m.set_pwm(800)
    m.step(10.0)
    assert m.state is GripperState.REST


def test_reported_pressure_noise_is_seeded() -> None:
    lines = []
    for _ in range(2):
        m = GripperModel(GripperParams(pressure_noise_std_kpa=0.5), np.random.default_rng(4))
        lines.append([m.status_line() for _ in range(20)])
    assert lines[0] == lines[1]
    assert len(set(lines[0])) > 1
    assert GripperModel(GripperParams()).pressure_kpa == 0.0  # truth is noiseless


# ---------------------------------------------------------------------- over a pty

@pytest.fixture
def device(tmp_path: Path) -> Iterator[GripperDevice]:
    dev = GripperDevice(GripperModel(QUIET), link_path=tmp_path / "gripper")
    yield dev
    dev.close()


@pytest.fixture
def port(device: GripperDevice) -> Iterator[serial.Serial]:
    s = serial.Serial(device.path, 115200, timeout=2.0)
    yield s
    s.close()


def send(device: GripperDevice, port: serial.Serial, data: bytes, t_s: float) -> None:
    """Write, then poll at the same simulation time until the device has answered (the
    kernel hands pty bytes over asynchronously; wall time only bounds the wait)."""
    port.write(data)
    port.flush()
    deadline = time.monotonic() + 5.0
    while not port.in_waiting and time.monotonic() < deadline:
        device.poll(t_s)
        time.sleep(0.001)


def lines(port: serial.Serial, n: int) -> list[str]:
    """The next ``n`` lines from the device."""
    out = []
    for _ in range(n):
        raw = port.readline()
        assert raw.endswith(b"\n"), f"timed out after {out}"
        out.append(raw.decode("ascii").rstrip("\n"))
    return out


def sim(device: GripperDevice, t0: float, t1: float, dt: float = 0.01) -> float:
    n = round((t1 - t0) / dt)
    for k in range(1, n + 1):
        device.poll(t0 + k * dt)
    return t0 + n * dt


def test_symlink_points_at_the_slave(device: GripperDevice, tmp_path: Path) -> None:
    assert device.path == str(tmp_path / "gripper")
    assert os.path.realpath(device.path) == os.path.realpath(device.slave_path)


def test_commands_over_the_pty_are_answered_ok_or_err(
    device: GripperDevice, port: serial.Serial
) -> None:
    send(device, port, b"VERSION\n", 0.001)
    assert lines(port, 1) == ["VERSION sav-gripper-sim 1"]  # and no echo of the command
    for cmd, reply in [(b"PWM 1600\n", "OK 1600"), (b"PWM 2000\n", "ERR range"),
                       (b"HELLO\n", "ERR unknown"), (b"\nPWM x\n", "ERR syntax")]:
        send(device, port, cmd, 0.001)
        assert lines(port, 1)[0].startswith(reply)
    assert device.model.pwm_us == 1600


def test_a_command_split_across_writes_is_reassembled(
    device: GripperDevice, port: serial.Serial
) -> None:
    port.write(b"PW")
    port.flush()
    device.poll(0.001)
    send(device, port, b"M 1200\r\n", 0.002)
    assert lines(port, 1) == ["OK 1200"]


def test_a_line_without_end_is_discarded_with_an_error(
    device: GripperDevice, port: serial.Serial
) -> None:
    send(device, port, b"A" * 300, 0.001)
    assert lines(port, 1) == ["ERR syntax: line too long"]
    send(device, port, b"PWM 1600\n", 0.002)
    assert lines(port, 1) == ["OK 1600"]


def test_status_lines_at_10hz_of_simulation_time_show_first_order_inflation(
    device: GripperDevice, port: serial.Serial
) -> None:
    t = sim(device, 0.0, 1.0)
    assert lines(port, 10) == ["P 0.0 REST"] * 10
    send(device, port, b"PWM 1600\n", t)
    assert lines(port, 1) == ["OK 1600"]
    t_cmd = t
    t = sim(device, t, t + 8.0, dt=0.004)
    status = lines(port, 80)  # 10 Hz of simulation time, whatever the poll period
    send(device, port, b"VERSION\n", t)
    assert lines(port, 1) == ["VERSION sav-gripper-sim 1"]  # nothing more in between
    pressures, states = [], []
    for k, ln in enumerate(status):
        tag, kpa, state = ln.split()
        assert tag == "P"
        pressures.append(float(kpa))
        states.append(state)
        t_line = t_cmd + 0.1 * (k + 1)
        expected = 60.0 * (1.0 - math.exp(-(t_line - t_cmd) / QUIET.tau_inflate_s))
        assert float(kpa) == pytest.approx(expected, abs=0.051)
    assert pressures == sorted(pressures)
    assert states[0] == "INFLATING" and states[-1] == "CLOSED"
    # Inflation takes seconds: still inflating 2 s after the command.
    assert states[19] == "INFLATING"


def test_status_query_answers_at_once(device: GripperDevice, port: serial.Serial) -> None:
    send(device, port, b"PWM 1600\n", 0.01)
    assert lines(port, 1) == ["OK 1600"]
    device.poll(0.05)
    send(device, port, b"STATUS\n", 0.06)
    (line,) = lines(port, 1)
    assert line.startswith("P ") and line.endswith(" INFLATING")


def test_the_client_may_close_and_reopen(device: GripperDevice) -> None:
    for k in range(2):
        with serial.Serial(device.path, 115200, timeout=2.0) as s:
            s.reset_input_buffer()
            t = 1.0 * k + 0.01
            send(device, s, f"PWM {1200 + 100 * k}\n".encode(), t)
            got = lines(s, 1)[0]
            while got.startswith("P "):  # status lines may come first: they are async
                got = lines(s, 1)[0]
            assert got == f"OK {1200 + 100 * k}"
        sim(device, t, t + 60.0, dt=0.05)  # nobody listening: lines are dropped, no error
    assert device.model.pwm_us == 1300
    with serial.Serial(device.path, 115200, timeout=2.0) as s:
        assert s.in_waiting <= 2048 + 32  # only a bounded backlog of stale lines


def test_close_removes_the_symlink(tmp_path: Path) -> None:
    dev = GripperDevice(GripperModel(QUIET), link_path=tmp_path / "g")
    assert (tmp_path / "g").is_symlink()
    dev.close()
    dev.close()
    assert not (tmp_path / "g").exists()


def test_a_hung_controller_says_nothing_and_answers_again_after(
    device: GripperDevice, port: serial.Serial
) -> None:
    sim(device, 0.0, 0.3)
    port.reset_input_buffer()
    device.silent = True
    port.write(b"PWM 1600\n")
    port.flush()
    time.sleep(0.05)
    sim(device, 0.3, 1.3)
    time.sleep(0.05)
    assert port.in_waiting == 0 and device.model.pwm_us == 800  # read nothing, said nothing
    device.silent = False
    send(device, port, b"STATUS\n", 1.31)
    assert lines(port, 1)[0].startswith("P ")


def test_unplugged_the_port_goes_away_under_its_client(
    device: GripperDevice, port: serial.Serial
) -> None:
    device.unplug()
    assert device.unplugged and not Path(device.path).exists()
    device.poll(1.0)  # nothing to poll: no error
    with pytest.raises(serial.SerialException):
        port.write(b"STATUS\n")
        port.flush()
        port.read(1)
