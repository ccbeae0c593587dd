"""The flight log: MAVLink traffic as a .tlog and the controller's internals as CSV.

One directory per flight holds three files (columns and format in docs/flight-log.md):

- ``mavlink.tlog``: every MAVLink packet sent or received, each as an 8-byte big-endian
  Unix time in microseconds followed by the raw packet (what QGroundControl, MAVExplorer
  and ``pymavlink.mavutil.mavlink_connection("x.tlog")`` read).
- ``controller.csv``: one row per control step (100 Hz), a header line naming each column
  with its unit.
- ``flight.json``: what flew (written once, by ``FlightLog.create``): this package's
  version, the start in UTC, the config's source and the SITL scenario, if any.

The control loop must never wait on the disk: ``record_*`` only formats the record and
appends it to an in-memory batch; ``drain()`` (called about once a second by the log
task, in a worker thread through ``run()``) writes and flushes the batch. When the disk
stalls for long, the batch is capped and further records are dropped and counted.
"""

from __future__ import annotations

import asyncio
import csv
import json
import struct
import threading
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt

from sav_offboard import package_version
from sav_offboard.control.types import AttitudeThrustCommand, ReferenceSample, VehicleState
from sav_offboard.frames import FloatArray

TLOG_NAME = "mavlink.tlog"
CONTROLLER_LOG_NAME = "controller.csv"
FLIGHT_INFO_NAME = "flight.json"

CONTROLLER_COLUMNS: tuple[str, ...] = (
    "t_s",
    "p_n_m", "p_e_m", "p_d_m",
    "v_n_m_s", "v_e_m_s", "v_d_m_s",
    "q_w", "q_x", "q_y", "q_z",
    "ref_p_n_m", "ref_p_e_m", "ref_p_d_m",
    "ref_v_n_m_s", "ref_v_e_m_s", "ref_v_d_m_s",
    "d_n_m_s2", "d_e_m_s2", "d_d_m_s2",
    "cmd_roll_rad", "cmd_pitch_rad", "cmd_yaw_rad", "cmd_thrust_norm", "cmd_thrust_acc_m_s2",
    "solve_time_s",
    "observer_on",
    "gripper_pwm_us", "gripper_p_kpa",
    "mission_state", "status", "failsafe",
    "inputs_time_s", "observer_time_s", "mission_time_s", "send_time_s", "log_time_s",
    "tick_time_s",
    "att_source", "fcu_tilt_x_rad", "fcu_tilt_y_rad",
)  # fmt: skip
"""The controller log's columns, in file order; units are in the names. Columns added
later go at the end, so that readers of older logs keep their places."""

PHASE_COLUMNS: tuple[str, ...] = (
    "inputs_time_s", "observer_time_s", "mission_time_s", "solve_time_s", "send_time_s",
    "log_time_s",
)  # fmt: skip
"""The measured phases of a tick, in the order they run; ``tick_time_s`` is the whole."""

MEASURED_COLUMNS = frozenset((*PHASE_COLUMNS, "tick_time_s"))
"""Columns of compute time measured on the wall clock: the only values in which two runs
of the same seeded lock-step flight may differ."""

_TIME_COLUMNS = CONTROLLER_COLUMNS[
    CONTROLLER_COLUMNS.index("failsafe") + 1 : CONTROLLER_COLUMNS.index("tick_time_s") + 1
]
"""The phase times, appended after the name columns; NaN when a log predates them."""

LATER_TEXT_COLUMNS = ("att_source",)
"""Name columns appended after the phase times; empty when a log predates them."""

_LATER_NUMBER_COLUMNS = ("fcu_tilt_x_rad", "fcu_tilt_y_rad")
"""Number columns appended after them; NaN when a log predates them."""

TEXT_COLUMNS = frozenset({"mission_state", "status", "failsafe", *LATER_TEXT_COLUMNS})
"""Columns holding names (enum members), not numbers."""

_N_LEADING = CONTROLLER_COLUMNS.index("mission_state")
_ROW_FORMAT = ",".join(
    ["%.6f"] * _N_LEADING + ["%s"] * 3 + ["%.9f"] * len(_TIME_COLUMNS)
    + ["%s"] * len(LATER_TEXT_COLUMNS) + ["%.6f"] * len(_LATER_NUMBER_COLUMNS)
) + "\n"
_NAN = float("nan")
_TLOG_STAMP = struct.Struct(">Q")


@dataclass(frozen=True)
class DriverTimes:
    """The driver's measured share of a tick, s (NaN: not measured).

    inputs_s: the links read and the snapshot built. send_s: the FCU requests, the
    gripper's pulse width and the setpoint encoded and sent. log_s, tick_s: the previous
    tick's record formatting and whole tick (a row is formatted before its own tick ends).
    """

    inputs_s: float = _NAN
    send_s: float = _NAN
    log_s: float = _NAN
    tick_s: float = _NAN


NO_DRIVER_TIMES = DriverTimes()


@dataclass(frozen=True)
class ControllerRecord:
    """One control step as the log keeps it.

    t_s: control time, s. state: the estimate the controller used (NED/FRD).
    reference: the reference sample at t_s. d_ned: the disturbance fed to the
    controller (3,), m/s^2, NED (zeros when the observer is off). command: the command
    sent. mission_state: a name. failsafe: the names of the failsafes raised at this
    step, ``;``-separated (empty: none; one raised at a step that wrote no row goes into
    the next row). gripper_pwm_us: pulse width wanted, us. gripper_p_kpa: last gripper
    pressure, kPa (NaN when unknown). observer_time_s, mission_time_s: the observer's and
    the mission's step, measured, s (NaN: not measured). att_source: whose attitude
    ``state`` holds, "mocap" or "fcu". fcu_tilt_frd (2,) rad: the FCU's tilt error
    added to the command sent (``core.fcu_tilt``; zeros when none was).
    """

    t_s: float
    state: VehicleState
    reference: ReferenceSample
    d_ned: FloatArray
    command: AttitudeThrustCommand
    observer_on: bool
    mission_state: str
    failsafe: str = ""
    gripper_pwm_us: float = float("nan")
    gripper_p_kpa: float = float("nan")
    observer_time_s: float = _NAN
    mission_time_s: float = _NAN
    att_source: str = ""
    fcu_tilt_frd: tuple[float, float] = (0.0, 0.0)

    def csv_line(self, times: DriverTimes = NO_DRIVER_TIMES) -> str:
        """The record as one CSV line (with its newline), in CONTROLLER_COLUMNS order;
        ``times``: the driver's phases of this tick."""
        s, r, c = self.state, self.reference, self.command
        values = (
            self.t_s,
            *np.asarray(s.p_ned, dtype=float).tolist(),
            *np.asarray(s.v_ned, dtype=float).tolist(),
            *np.asarray(s.q_ned_frd, dtype=float).tolist(),
            *np.asarray(r.p_ned, dtype=float).tolist(),
            *np.asarray(r.v_ned, dtype=float).tolist(),
            *np.asarray(self.d_ned, dtype=float).tolist(),
            c.roll_rad, c.pitch_rad, c.yaw_rad, c.thrust_norm, c.thrust_acc_m_s2,
            c.solve_time_s,
            1.0 if self.observer_on else 0.0,
            self.gripper_pwm_us, self.gripper_p_kpa,
            _text(self.mission_state), _text(c.status.name), _text(self.failsafe),
            times.inputs_s, self.observer_time_s, self.mission_time_s, times.send_s,
            times.log_s, times.tick_s,
            _text(self.att_source), *self.fcu_tilt_frd,
        )  # fmt: skip
        return _ROW_FORMAT % values


def _text(value: str) -> str:
    # Names never hold commas or newlines; guard anyway so a row stays one row.
    return value.replace(",", ";").replace("\n", " ")


@dataclass(frozen=True)
class FlightInfo:
    """What flew, beyond what the logs themselves say; ``flight.json`` records it.

    config_source: where the daemon's config came from (a file's path, or ``<sitl NAME>``
    for a SITL flight's); None when the caller did not say. scenario: the SITL scenario
    flown (a shipped one's name or a file's path); None for a flight of a vehicle.
    """

    config_source: str | None = None
    scenario: str | None = None

    def document(self, start_unix_s: float) -> dict[str, str | None]:
        """The flight.json document: ``version`` (this package's), ``start_utc`` (ISO 8601,
        ms, ``Z``; start_unix_s is Unix time in s), ``config_source`` and ``scenario``."""
        start = datetime.fromtimestamp(start_unix_s, UTC).isoformat(timespec="milliseconds")
        return {
            "version": package_version(),
            "start_utc": start.replace("+00:00", "Z"),
            "config_source": self.config_source,
            "scenario": self.scenario,
        }


class FlightLog:
    """The log of one flight, in its own directory.

    ``record_mavlink`` and ``record_controller`` are cheap and safe to call from the
    event loop; ``drain`` does the disk I/O and may run in another thread.
    """

    def __init__(self, directory: Path, max_pending: int = 200_000) -> None:
        """Open (create) the log files in ``directory``.

        max_pending: records of each kind held in memory before new ones are dropped.
        """
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.tlog_path = self.directory / TLOG_NAME
        self.controller_path = self.directory / CONTROLLER_LOG_NAME
        self._max_pending = max_pending
        self._tlog: IO[bytes] | None = open(self.tlog_path, "ab", buffering=1 << 20)  # noqa: SIM115
        self._csv: IO[str] | None = open(  # noqa: SIM115
            self.controller_path, "a", buffering=1 << 20, encoding="ascii", newline=""
        )
        if self.controller_path.stat().st_size == 0:
            self._csv.write(",".join(CONTROLLER_COLUMNS) + "\n")
        self._pending_lock = threading.Lock()
        self._write_lock = threading.Lock()
        self._mavlink: list[bytes] = []
        self._controller: list[str] = []
        self.dropped_mavlink = 0
        """MAVLink packets dropped because the batch was full."""
        self.dropped_controller = 0
        """Controller rows dropped because the batch was full."""

    @classmethod
    def create(
        cls,
        log_dir: Path | str,
        start_unix_s: float,
        max_pending: int = 200_000,
        info: FlightInfo | None = None,
    ) -> FlightLog:
        """A new flight directory ``flight-YYYYmmdd-HHMMSS`` (UTC) under ``log_dir``, with
        its ``flight.json`` written from ``info`` (None: nothing known but the version and
        the start).

        start_unix_s: the flight's start, Unix time in s. A suffix ``-1``, ``-2``... is
        added when the name is taken.
        """
        base = Path(log_dir)
        stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime(start_unix_s))
        candidate = base / f"flight-{stamp}"
        n = 0
        while candidate.exists():
            n += 1
            candidate = base / f"flight-{stamp}-{n}"
        flight_log = cls(candidate, max_pending=max_pending)
        document = (info or FlightInfo()).document(start_unix_s)
        text = json.dumps(document, indent=2) + "\n"
        (flight_log.directory / FLIGHT_INFO_NAME).write_text(text, encoding="utf-8")
        return flight_log

    def record_mavlink(self, packet: bytes, t_unix_s: float) -> None:
        """Queue one raw MAVLink packet (as on the wire) seen or sent at ``t_unix_s``.

        t_unix_s: Unix time in s (the .tlog format stores wall-clock microseconds).
        """
        data = _TLOG_STAMP.pack(int(t_unix_s * 1e6)) + bytes(packet)
        with self._pending_lock:
            if len(self._mavlink) >= self._max_pending:
                self.dropped_mavlink += 1
                return
            self._mavlink.append(data)

    def record_controller(
        self, record: ControllerRecord, times: DriverTimes = NO_DRIVER_TIMES
    ) -> None:
        """Queue one controller row (formatted now, so the writer only copies bytes);
        ``times``: the driver's phases of its tick."""
        line = record.csv_line(times)
        with self._pending_lock:
            if len(self._controller) >= self._max_pending:
                self.dropped_controller += 1
                return
            self._controller.append(line)

    @property
    def pending(self) -> int:
        """Records waiting for ``drain``."""
        with self._pending_lock:
            return len(self._mavlink) + len(self._controller)

    def drain(self) -> int:
        """Write and flush everything queued so far; returns the number of records.

        Blocking disk I/O: call it from a worker thread (``run`` does) or at shutdown.
        """
        with self._write_lock:
            with self._pending_lock:
                mav, self._mavlink = self._mavlink, []
                ctl, self._controller = self._controller, []
            if self._tlog is None or self._csv is None:
                return 0
            if mav:
                self._tlog.write(b"".join(mav))
                self._tlog.flush()
            if ctl:
                self._csv.write("".join(ctl))
                self._csv.flush()
            return len(mav) + len(ctl)

    async def run(self, period_s: float = 1.0) -> None:
        """The log task: drain every ``period_s`` in a worker thread; on exit, drain and close.

        Cancel it to stop; the final drain happens in ``finally`` so nothing queued is lost.
        """
        try:
            while True:
                await asyncio.sleep(period_s)
                await asyncio.to_thread(self.drain)
        finally:
            self.close()

    def close(self) -> None:
        """Drain what is queued and close both files (idempotent)."""
        self.drain()
        with self._write_lock:
            for f in (self._tlog, self._csv):
                if f is not None:
                    f.close()
            self._tlog = None
            self._csv = None

    def __enter__(self) -> FlightLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_controller_log(path: Path | str) -> dict[str, npt.NDArray[Any]]:
    """Read a controller CSV into columns: name -> array (n,).

    Numeric columns become float64 arrays; the name columns (mission_state, status,
    failsafe, att_source) become arrays of str. A flight directory may be given instead
    of the file.
    A log written before the phase times were (no ``tick_time_s`` and the like) gets
    those columns as NaN; one written before ``att_source`` gets it as empty strings
    and the ``fcu_tilt_*`` columns as NaN.
    """
    p = Path(path)
    if p.is_dir():
        p = p / CONTROLLER_LOG_NAME
    with open(p, newline="", encoding="ascii") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = [row for row in reader if len(row) == len(header)]
    columns: dict[str, npt.NDArray[Any]] = {}
    for i, name in enumerate(header):
        values = [row[i] for row in rows]
        if name in TEXT_COLUMNS:
            columns[name] = np.array(values, dtype=str)
        else:
            columns[name] = np.array([float(v) for v in values], dtype=np.float64)
    for name in (*_TIME_COLUMNS, *_LATER_NUMBER_COLUMNS):
        if name not in columns:
            columns[name] = np.full(len(rows), np.nan)
    for name in LATER_TEXT_COLUMNS:
        if name not in columns:
            columns[name] = np.full(len(rows), "", dtype=str)
    return columns
