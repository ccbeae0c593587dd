"""Instructions per control tick, counted by callgrind: a figure the machine's load does
not move, so a regression shows even on a noisy VM.

    python -m bench.tick_instructions [--ticks 200] [--json]
    python -m bench.tick_instructions --qemu qemu-aarch64 --qemu-plugin libsavinsn.so [--json]

Flies the flight core (``FlightCore.step``: observer, mission, the DOMPC's acados solve)
of the shipped ``hover`` mission in-process against a kinematic vehicle (it takes the
commanded attitude at once and accelerates with the commanded thrust; seeded noise on the
measurements), and sends each setpoint the daemon's way (``FcuLink.send_attitude_target``:
pymavlink's encode, then a UDP datagram to a local socket). Once the mission hovers, the
next ``--ticks`` ticks are counted under ``valgrind --tool=callgrind`` with collection
on inside a marker C function wrapped around each tick only (``--toggle-collect``), so
start-up, the vehicle and the warm-up are not counted. The phases are wrapped in marker
functions of their own; their inclusive counts less the cost of an empty wrapper
(calibrated alongside) give the split. Instructions are user-space only: the kernel's
share of the send is not in them.

With ``--qemu`` the same flight is counted by qemu-user instead, for a machine valgrind
cannot run the flight on (arm64 under emulation): ``bench/qemu_insn_count.c``, a qemu TCG
plugin (built as its header says), counts the guest instructions the same markers enclose,
which now mark with a system call the plugin watches (``SAV_INSN_SYSCALL``). Both count
user-space instructions of the marked thread as the CPU executes them; the ``--qemu``
count of an x86_64 flight (``qemu-x86_64 -cpu max``) checks it against callgrind's.

One JSON line: instructions per tick (mean) and per phase, ticks, arch, machine, the
Python version and the counter's. Needs valgrind (or qemu-user and the plugin) and a C
compiler (the marker functions are compiled at run time). The counts depend on the
Python, numpy and acados builds, not on the load: compare figures of one environment.
"""

from __future__ import annotations

import argparse
import asyncio
import ctypes
import gc
import json
import os
import platform
import re
import shutil
import socket
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

PHASES = ("observer", "mission", "solve", "send")
"""The phases split out of a tick; the rest of ``FlightCore.step`` is ``core_other``."""

SAV_INSN_SYSCALL = 0x5A0F
"""The system call no kernel has that ``bench/qemu_insn_count.c`` takes as a marker."""

_MARKS_C = """\
typedef void (*sav_cb)(void);
#ifdef SAV_QEMU
/* qemu_insn_count.c's markers: an unknown system call, answered ENOSYS */
#include <unistd.h>
#define SAV_ON syscall(SAV_QEMU, 1L)
#define SAV_OFF syscall(SAV_QEMU, 2L)
#define SAV_START
#define SAV_DUMP(name, index) syscall(SAV_QEMU, 3L, index)
#else
#include <valgrind/callgrind.h>
#define SAV_ON CALLGRIND_TOGGLE_COLLECT
#define SAV_OFF CALLGRIND_TOGGLE_COLLECT
#define SAV_START CALLGRIND_START_INSTRUMENTATION
#define SAV_DUMP(name, index) CALLGRIND_DUMP_STATS_AT(name)
#endif
/* f() with the collection toggled around it, or plainly (the same call cost) */
void sav_collect(sav_cb f) { SAV_ON; f(); SAV_OFF; }
void sav_plain(sav_cb f) { f(); }
void sav_start(void) { SAV_START; }
void sav_dump(const char* name, long index) { SAV_DUMP(name, index); }
"""
_CB = ctypes.CFUNCTYPE(None)
_WARMUP_LIMIT_S = 30.0
SEGMENTS = ("empty", "tick", *PHASES)
"""What each run of ``--ticks`` ticks counts, in order ("empty": the wrapper alone)."""


def _build_marks(workdir: Path, qemu: bool) -> Path:
    """Compile the marker functions: callgrind's client requests, or (``qemu``) the
    plugin's system call."""
    src, lib = workdir / "marks.c", workdir / "libsavmarks.so"
    src.write_text(_MARKS_C)
    cc = os.environ.get("CC", "cc")
    flags = [f"-DSAV_QEMU={SAV_INSN_SYSCALL}"] if qemu else []
    cmd = [cc, "-O1", "-shared", "-fPIC", *flags, "-o", str(lib), str(src)]
    subprocess.run(cmd, check=True)
    return lib


class _Marked:
    """``fn`` called through a marker C function: with the collection toggled around it
    while ``counting[0]`` is its segment, else plainly (so the call costs the same)."""

    def __init__(
        self, marks: Any, name: str, counting: list[str], fn: Callable[..., Any]
    ) -> None:
        self._marks, self._name, self._counting, self._fn = marks, name, counting, fn
        self._args: tuple[Any, ...] = ()
        self._result: Any = None
        self._cb = _CB(self._run)

    def _run(self) -> None:
        self._result = self._fn(*self._args)

    def __call__(self, *args: Any) -> Any:
        self._args = args
        if self._counting[0] == self._name:
            self._marks.sav_collect(self._cb)
        else:
            self._marks.sav_plain(self._cb)
        result, self._result, self._args = self._result, None, ()
        return result


def _worker(ticks: int, marks_lib: Path) -> None:
    """The flight, run inside callgrind (``--worker``)."""
    import numpy as np

    from sav_offboard.config import parse_config
    from sav_offboard.control.observer import Measurement
    from sav_offboard.core.flight import FcuRequest, FlightCore
    from sav_offboard.core.snapshot import TelemetrySnapshot
    from sav_offboard.frames import GRAVITY_M_S2, quat_to_rotmat
    from sav_offboard.harness.missions import sitl_config
    from sav_offboard.links.fcu import FcuLink
    from sav_offboard.mission.types import MissionState

    marks = ctypes.CDLL(str(marks_lib))
    marks.sav_dump.argtypes = [ctypes.c_char_p, ctypes.c_long]
    with tempfile.TemporaryDirectory() as tmp:
        ports = {"onboard": 1, "tcp": 1, "mocap": 1}
        config = parse_config(sitl_config("hover", None, Path(tmp), ports), "<hover>")
    core = FlightCore(config.control, config.mission, hover_thrust_norm=0.5)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.setblocking(False)
    link = FcuLink(f"udpout:127.0.0.1:{sink.getsockname()[1]}")
    loop = asyncio.new_event_loop()  # the link opens on a loop, as in the daemon

    async def open_link() -> None:
        link.open()

    loop.run_until_complete(open_link())
    rng = np.random.default_rng(7)
    dt_s = core.period_s

    # the vehicle: takes the commanded attitude at once, accelerates with the thrust
    p, v = np.zeros(3), np.zeros(3)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    a_frd = np.array([0.0, 0.0, -GRAVITY_M_S2])
    armed = in_offboard = False
    g_ned = np.array([0.0, 0.0, GRAVITY_M_S2])

    def send(now_s: float, cmd: Any) -> None:
        link.send_attitude_target(int(now_s * 1e3), cmd.q_ned_frd, cmd.thrust_norm)

    def tick(now_s: float) -> Any:
        p_meas, v_meas = p + rng.normal(0, 1e-3, 3), v + rng.normal(0, 1e-2, 3)
        z = Measurement(p_ned=p_meas, v_ned=v_meas, a_frd=a_frd + rng.normal(0, 5e-2, 3))
        snap = TelemetrySnapshot(
            p_ned=p_meas, v_ned=v_meas, q_ned_frd=q.copy(), measurement=z,
            armed=armed, in_offboard=in_offboard, mocap_age_s=0.0, landed=not armed,
        )  # fmt: skip
        out = core.step(now_s, snap)
        if out.command is not None:
            send_marked(now_s, out.command)
        return out

    send_marked: Callable[..., Any] = send

    def fly(out: Any) -> None:
        nonlocal p, v, q, a_frd, armed, in_offboard
        for request in out.requests:
            in_offboard = in_offboard or request is FcuRequest.OFFBOARD
            armed = armed or request is FcuRequest.ARM
        cmd = out.command
        if cmd is None or not armed:
            return
        q = cmd.q_ned_frd
        thrust_frd = np.array([0.0, 0.0, -cmd.thrust_acc_m_s2])
        a_ned = quat_to_rotmat(q) @ thrust_frd + g_ned
        if p[2] >= 0.0 and a_ned[2] > 0.0:  # on the ground
            a_ned[:] = 0.0
        v = v + a_ned * dt_s
        p = p + v * dt_s
        if p[2] > 0.0:
            p[2], v[2] = 0.0, 0.0
        a_frd = thrust_frd
        while True:
            try:
                sink.recv(512)
            except BlockingIOError:
                break

    now_s = 0.0
    while True:  # warm-up, not counted: take-off until the mission hovers
        out = tick(now_s)
        fly(out)
        now_s = round(now_s + dt_s, 9)
        if out.status.mission_state == MissionState.HOVER.name:
            break
        if now_s > _WARMUP_LIMIT_S:
            raise SystemExit(f"no HOVER within {_WARMUP_LIMIT_S} s: {out.status.text}")

    # the phases through their markers (the core's own objects, wrapped in place)
    counting = [""]

    def marked(name: str, fn: Callable[..., Any]) -> _Marked:
        return _Marked(marks, name, counting, fn)

    core._observe = marked("observer", core._observe)  # type: ignore[method-assign, assignment]
    core.mission.step = marked("mission", core.mission.step)  # type: ignore[method-assign, assignment]
    core.controller.command = marked(  # type: ignore[method-assign, assignment]
        "solve", core.controller.command
    )
    send_marked = marked("send", send)
    empty = marked("empty", lambda: None)
    tick_marked = marked("tick", tick)

    gc.collect()
    gc.freeze()  # as the daemon does after bring-up (daemon.gcpause)
    marks.sav_start()
    states = set()
    for segment in SEGMENTS:
        counting[0] = segment
        for _ in range(ticks):
            if segment == "empty":
                empty()
                continue
            out = tick_marked(now_s)
            states.add(out.status.mission_state)
            if out.command is None or not out.command.ok:
                raise SystemExit(f"the counted ticks must fly: {out.status.text}")
            fly(out)
            now_s = round(now_s + dt_s, 9)
        marks.sav_dump(segment.encode(), SEGMENTS.index(segment))
    link.close()
    loop.close()
    print(json.dumps({
        "states": sorted(states), "p_ned_m": [round(float(x), 3) for x in p],
        "arch": platform.machine(), "python": platform.python_version(),
    }))  # fmt: skip


def _segment_counts(out_file: Path) -> dict[str, int]:
    """Instructions of each dump (``sav_dump(name)``) in callgrind's output files."""
    counts: dict[str, int] = {}
    for part in sorted(out_file.parent.glob(out_file.name + "*")):
        text = part.read_text(errors="replace")
        name = re.search(r"^desc: Trigger: Client Request: (\w+)", text, re.M)
        total = re.search(r"^(?:totals|summary): (\d+)", text, re.M)
        if name and total:
            counts[name.group(1)] = int(total.group(1))
    return counts


def _qemu_counts(out_file: Path) -> dict[str, int]:
    """Instructions of each dump (``dump <segment index> <count>``) the plugin wrote."""
    counts: dict[str, int] = {}
    for line in out_file.read_text().splitlines():
        _, index, count = line.split()
        counts[SEGMENTS[int(index)]] = int(count)
    return counts


def _version(cmd: list[str]) -> str:
    out = subprocess.run(cmd, capture_output=True, text=True)
    return out.stdout.strip().splitlines()[0] if out.stdout.strip() else "unknown"


def _counted_run(ticks: int, qemu: list[str] | None) -> tuple[dict[str, int], dict[str, Any]]:
    """Fly the worker under callgrind (``qemu`` None) or under ``qemu`` (the qemu-user
    command with its plugin); the instructions of each segment and the flight's line."""
    if qemu is None and (shutil.which("valgrind") is None
                         or shutil.which("callgrind_annotate") is None):  # fmt: skip
        raise SystemExit("valgrind (with callgrind_annotate) is needed: apt-get install valgrind")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        lib = _build_marks(work, qemu is not None)
        out_file = work / ("qemu.out" if qemu else "callgrind.out")
        worker = [
            sys.executable, "-m", "bench.tick_instructions", "--worker",
            "--ticks", str(ticks), "--marks", str(lib),
        ]  # fmt: skip
        if qemu is None:
            counter = [
                "valgrind", "--tool=callgrind", f"--callgrind-out-file={out_file}",
                "--instr-atstart=no", "--collect-atstart=no",
            ]  # fmt: skip
        else:
            plugin, *rest = qemu[1:]
            counter = [qemu[0], *rest, "-plugin", f"{plugin},out={out_file}"]
        env = {**os.environ, "PYTHONHASHSEED": "0"}
        run = subprocess.run(counter + worker, env=env, capture_output=True, text=True)
        if run.returncode != 0:
            raise SystemExit(f"the counted flight failed:\n{run.stderr[-3000:]}")
        flight = json.loads(run.stdout.strip().splitlines()[-1])
        counts = _qemu_counts(out_file) if qemu else _segment_counts(out_file)
    missing = set(SEGMENTS) - set(counts)
    if missing:
        raise SystemExit(f"no count for {sorted(missing)} in the counter's output")
    return counts, flight


def measure(ticks: int, qemu: list[str] | None = None) -> dict[str, Any]:
    """Run the counted flight under callgrind, or under ``qemu`` ([qemu-user binary,
    plugin library, further qemu options]); the figures as a JSON-ready dict."""
    counts, flight = _counted_run(ticks, qemu)
    wrapper = counts["empty"] / ticks
    # each tick holds its own wrapper and one plain wrapper per phase
    tick_total = counts["tick"] / ticks - wrapper * (1 + len(PHASES))
    per_phase = {phase: counts[phase] / ticks - wrapper for phase in PHASES}
    per_phase["core_other"] = tick_total - sum(per_phase.values())
    counter: dict[str, Any]
    if qemu is None:
        counter = {"counter": "callgrind", "valgrind": _version(["valgrind", "--version"])}
    else:
        counter = {"counter": "qemu-user plugin (bench/qemu_insn_count.c)",
                   "qemu": _version([qemu[0], "--version"]), "qemu_options": qemu[2:]}  # fmt: skip
    return {
        "bench": "tick_instructions",
        "instructions_per_tick": round(tick_total),
        "per_phase": {k: round(v) for k, v in per_phase.items()},
        "wrapper_instructions": round(wrapper),
        "ticks": ticks,
        "mission_states": flight["states"],
        "arch": flight["arch"],
        "machine": platform.node(),
        "python": flight["python"],
        **counter,
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m bench.tick_instructions",
                                description=__doc__.split("\n\n")[0])  # fmt: skip
    p.add_argument("--ticks", type=int, default=200, help="ticks counted (default 200)")
    p.add_argument("--json", action="store_true", help="one JSON line only")
    p.add_argument("--qemu", metavar="QEMU_USER",
                   help="count under this qemu-user binary (e.g. qemu-aarch64) and "
                   "--qemu-plugin, not callgrind")  # fmt: skip
    p.add_argument("--qemu-plugin", type=Path, metavar="SO",
                   help="bench/qemu_insn_count.c built as its header says")  # fmt: skip
    p.add_argument("--qemu-cpu", metavar="MODEL",
                   help="qemu's -cpu (qemu-x86_64 needs max: the builds use AVX2)")  # fmt: skip
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--marks", type=Path, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.ticks < 1:
        p.error("--ticks must be >= 1")
    if args.worker:
        _worker(args.ticks, args.marks)
        return
    qemu = None
    if args.qemu:
        if args.qemu_plugin is None or not args.qemu_plugin.is_file():
            p.error("--qemu needs --qemu-plugin, the built bench/qemu_insn_count.c")
        cpu = ["-cpu", args.qemu_cpu] if args.qemu_cpu else []
        qemu = [args.qemu, str(args.qemu_plugin.resolve()), *cpu]
    result = measure(args.ticks, qemu)
    if not args.json:
        phases = ", ".join(f"{k} {v / 1e3:.0f}k" for k, v in result["per_phase"].items())
        print(f"{result['instructions_per_tick'] / 1e6:.3f} M instructions per tick "
              f"({phases}) over {args.ticks} ticks, {result['arch']}", file=sys.stderr)  # fmt: skip
    print(json.dumps(result))


if __name__ == "__main__":
    main()
