"""The simulator runner: plant + simulated autopilot + mocap + gripper, on sockets.

One loop, a 1 ms physics tick (the plant at 1 kHz), the flight controller's control
step every 4 ms (250 Hz), MAVLink streams leaving on the tick they fall due. Per tick at
sim time t, in this order: mocap samples released at t go out, the flight controller's
messages due at t go out, (lock-step: wait for the client here), the control step runs
if due, then the plant advances one millisecond.

Sockets, like PX4 SITL: the onboard link is bound to 14580 and sends to 14540, the
ground-station link is bound to 18570 and sends to 14550; each link answers whoever
talked to it first (the peer is learnt from the first datagram holding a valid
message). Mocap samples go out as ATT_POS_MOCAP and ODOMETRY (estimator type MOCAP,
what a VICON bridge sends) from their own socket to 14560. A datagram that does not
decode is dropped and counted.

Time modes:
- real time (``speed`` 1) or accelerated (``speed`` X): sim time follows the wall clock
  times X; if the machine cannot keep up, sim time runs as fast as it can.
- lock-step: the sim never runs more than one control step (``step_s``) of sim time
  past the arrival of the last setpoint (SET_ATTITUDE_TARGET or
  SET_POSITION_TARGET_LOCAL_NED, any target, any mode); before the first one it runs
  one step and waits. Datagrams are only read while it waits, so what a client sends
  between two setpoints takes effect at the same sim time in every run: same seed and
  same client => same flight. The gripper's serial port is read at the same points.
  A client that commands nothing steps the sim with TIMESYNC requests. Each TIMESYNC
  request is answered once the next step's messages (mocap first) have been sent, so a
  client that ticks on the answers, one with each setpoint or alone, reads every step
  whole; one that follows a setpoint rides with its step and is not a second token. The
  sim's thread keeps to one CPU, so that loopback delivers its sends in their order
  across sockets as well. What a step has to send is held until the step is complete and
  then goes out in as few datagrams as will do, mocap first (ArduPilot's UDP ports pack
  whole frames into a datagram the same way): a client is woken once a step, not once a
  message, and a reply to what came in while waiting goes out before the wait goes on.

All time stamps sent (time_boot_ms, time_usec, TIMESYNC) are sim time (ArduPilot's: time
since its own boot).

Personalities (``SimConfig.autopilot``): "px4" (``sitl.px4``) or "ardupilot"
(``sitl.ardupilot``, an ArduCopter), built by ``sitl.autopilots`` and driven through
``sitl.common.personality.Personality`` only. A TCP link (``tcp_port``; ArduPilot SITL
serves SERIAL0 on 5760) is a listening socket: several clients may be connected at
once, each with its own stream parser, all getting what the link sends; a client
leaving is survived, and the link's message rates stay. An ArduCopter with
``wait_for_client`` (ArduPilot SITL's default) runs nothing, and sim time does not
start, until the first client connects on TCP or a first datagram arrives on a UDP
link. In lock-step, messages from a TCP stream count one by one (a token ends a wait,
the messages after it wait for the next), so how the kernel splits the stream does not
change a run.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import os
import selectors
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path

from sitl.autopilots import AUTOPILOTS, build_personality
from sitl.common.mavlink import Message, mavlink
from sitl.common.personality import (
    Face,
    FlightController,
    FlightState,
    Params,
    Personality,
    PersonalityError,
)
from sitl.common.signing import KEY_BYTES, KeyStore, ticks_at
from sitl.faults import LinkFaults, gripper_silent
from sitl.gripper_device import GripperDevice, GripperModel
from sitl.links import (
    SIGNATURE_REFUSED,
    Address,
    TcpClient,
    TcpLink,
    UdpLink,
    frames_in_datagrams,
    pack,
)
from sitl.mocap_model import MocapModel, MocapSample
from sitl.objects import GraspEvent, GraspWorld
from sitl.payload import PayloadSchedule
from sitl.plant import Plant
from sitl.scenario import Scenario
from sitl.truth import TruthRecorder

log = logging.getLogger("sitl")

PHYSICS_DT_S = 0.001
CONTROL_EVERY_TICKS = 4
SETPOINT_TYPES = frozenset({"SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED"})
FAULTED_LINKS = frozenset({"onboard", "tcp"})
"""The companion's links, which a scenario's ``faults.fcu_link`` acts on (not the GCS's)."""
LOCKSTEP_STALL_S = 1.0
"""Lock-step: with no step token for this long (wall clock), run on at real time, so that
a client that stopped (a cut link, a crashed daemon) meets the FCU's own failsafes."""


def is_step_token(msg: Message) -> bool:
    """Whether a message lets a lock-step simulation advance one step: a setpoint, or a
    TIMESYNC request (tc1 == 0), which a client that commands nothing still sends. (A
    TIMESYNC request that comes right after a setpoint on the same link rides with that
    setpoint's step instead: ``Simulator._take``.)"""
    name = msg.get_type()
    return name in SETPOINT_TYPES or is_timesync_request(msg)


def is_timesync_request(msg: Message) -> bool:
    """A TIMESYNC that asks for the FCU's time (tc1 == 0), not an answer."""
    return msg.get_type() == "TIMESYNC" and msg.tc1 == 0


def _pin_to_one_cpu() -> None:
    """Keep the calling thread on one CPU. Loopback delivers a datagram through the
    sending CPU's backlog queue, so sends from one CPU reach their sockets in the order
    they were made, across sockets too: a client that has read a step's last message
    then finds that step's mocap samples already waiting on their own socket. A thread
    that moved between two sends could have them delivered the other way round."""
    with contextlib.suppress(AttributeError, OSError, IndexError):
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[threading.get_native_id() % len(cpus)]})


class SimError(RuntimeError):
    """The simulator cannot start (a port in use, a bad address)."""


def parse_hostport(text: str) -> Address:
    """"HOST:PORT" -> (host, port); ValueError if malformed."""
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"expected HOST:PORT, got {text!r}")
    p = int(port)
    if not 0 <= p <= 65535:
        raise ValueError(f"port out of range in {text!r}")
    return host, p


@dataclass(frozen=True)
class SimConfig:
    """How to run. Ports 0 bind an ephemeral port (see ``Simulator.ports``).

    speed: sim seconds per wall second (1 = real time) when not lock-step.
    step_s: lock-step control step, s. duration_s: stop at this sim time (None: never).
    seed: overrides the scenario's seed. gripper_link: symlink to create to the pty.
    mocap_ids: (system, component) the mocap source sends as.
    first_heartbeat_s: sim time of the first heartbeat (a real PX4 needs about 1.7 s).
    autopilot: "px4" or "ardupilot". tcp_port: the TCP link's port (None: none; ArduPilot
    SITL uses 5760). wait_for_client: ArduPilot with a TCP link starts nothing (sim time
    included) until a first client connects (or a datagram arrives on a UDP link). defaults:
    ArduPilot .parm files applied over the parameter defaults, in order (ArduPilot only).
    """

    bind_host: str = "127.0.0.1"
    onboard_port: int = 14580
    gcs_port: int = 18570
    mocap_port: int = 0
    onboard_target: Address = ("127.0.0.1", 14540)
    gcs_target: Address | None = ("127.0.0.1", 14550)
    mocap_target: Address | None = ("127.0.0.1", 14560)
    lockstep: bool = False
    speed: float = 1.0
    step_s: float = 0.01
    duration_s: float | None = None
    seed: int | None = None
    gripper: bool = True
    gripper_link: str | None = None
    mocap_ids: tuple[int, int] = (1, 197)
    first_heartbeat_s: float = 0.0
    autopilot: str = "px4"
    tcp_port: int | None = None
    wait_for_client: bool = True
    defaults: tuple[str, ...] = ()
    clock_rate: float = 1.0
    """FCU seconds per sim second in the time stamps sent (a slow or fast crystal)."""
    signing_store: str | None = None
    """The file the autopilot keeps its signing key and timestamp in (PX4's SD card,
    ArduPilot's storage), loaded at boot and written by SETUP_SIGNING; None: kept for the
    run only."""
    signing_key: bytes | None = None
    """A 32-byte signing key provisioned before boot (as by an earlier SETUP_SIGNING)."""
    mocap_signing_key: bytes | None = None
    """The mocap source signs with this 32-byte key (a bridge that signs)."""

    def __post_init__(self) -> None:
        if self.autopilot not in AUTOPILOTS:
            raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOTS)}, "
                             f"got {self.autopilot!r}")
        if self.defaults and self.autopilot != "ardupilot":
            raise ValueError("defaults (.parm files) are for the ArduPilot personality")
        if not self.speed > 0.0 or not math.isfinite(self.speed):
            raise ValueError(f"speed must be > 0, got {self.speed}")
        if not self.clock_rate > 0.0 or not math.isfinite(self.clock_rate):
            raise ValueError(f"clock_rate must be > 0, got {self.clock_rate}")
        if not self.step_s >= PHYSICS_DT_S:
            raise ValueError(f"step_s must be >= {PHYSICS_DT_S}, got {self.step_s}")
        for name in ("signing_key", "mocap_signing_key"):
            key = getattr(self, name)
            if key is not None and len(key) != KEY_BYTES:
                raise ValueError(f"{name} must be {KEY_BYTES} bytes, got {len(key)}")


@dataclass
class SimStats:
    """Counters of one run."""

    ticks: int = 0
    datagrams_in: int = 0
    datagrams_bad: int = 0
    messages_in: int = 0
    messages_out: int = 0
    send_errors: int = 0
    mocap_out: int = 0
    setpoints: int = 0
    tcp_clients: int = 0
    bad_by_link: dict[str, int] = field(default_factory=dict)


class Simulator:
    """The whole SITL. ``run()`` blocks; ``start()``/``stop()`` run it in a thread.

    Sockets are bound on construction, so ``ports`` is known before running.
    """

    def __init__(self, scenario: Scenario, config: SimConfig | None = None) -> None:
        self.config = cfg = config or SimConfig()
        if cfg.seed is not None:
            scenario = replace(scenario, seed=int(cfg.seed))
        self.scenario = sc = scenario
        p0 = tuple(float(x) for x in sc.start_p_ned)
        self.plant = Plant(sc.vehicle, sc.env, sc.rng("plant"), p0, sc.start_yaw_rad)
        try:
            self.personality: Personality = build_personality(
                cfg.autopilot, sc, cfg.tcp_port is not None, cfg.first_heartbeat_s,
                cfg.defaults)
        except PersonalityError as e:
            raise SimError(str(e)) from e
        self.params: Params = self.personality.params
        self.fcu: FlightController = self.personality.fcu
        self.face: Face = self.personality.face
        self.face.clock_rate = cfg.clock_rate
        self.mocap = MocapModel(sc.noise.mocap, sc.rng("mocap"))
        self._mocap_rate = sc.noise.mocap.rate_hz
        self._mocap_next_s = 0.0
        self.payloads = PayloadSchedule(sc.payload_events)
        self.grasp = GraspWorld(sc.objects, sc.gripper_geometry, self.plant.terrain,
                                sc.rng("grasp"))
        self._has_objects = bool(sc.objects)
        self.gripper: GripperDevice | None = None
        if cfg.gripper:
            self.gripper = GripperDevice(GripperModel(sc.gripper, sc.rng("gripper")),
                                         link_path=cfg.gripper_link,
                                         delivery_wait_s=0.005 if cfg.lockstep else 0.0)
        self.faults = sc.faults
        self.link_faults = LinkFaults(sc.faults, sc.rng("faults"))
        self._battery_drops = sorted(sc.faults.battery_drops, key=lambda d: d.at_s)
        self._battery_drop_from: float | None = None
        """The charge when the drop under way began (None: none under way)."""
        self.stats = SimStats()
        self.truth = TruthRecorder()
        self._k = 0
        self._motor = (0.0, 0.0, 0.0, 0.0)
        self._truth = self.plant.state
        self._horizon_s = cfg.step_s
        self._stalled = False
        self._deferred_timesync: list[tuple[int, Message]] = []
        self._after_setpoint: set[int] = set()
        """Links whose last message was a setpoint (a TIMESYNC request next rides with it)."""
        self._token_this_stop = False
        self.grasp_events: list[GraspEvent] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._links: list[UdpLink | TcpLink] = []
        self._tcp: TcpLink | None = None
        self._pending: deque[tuple[int, Message]] = deque()
        self._mocap_sock: socket.socket | None = None
        self._mocap_held: list[bytes] = []
        """Lock-step: this step's mocap frames, sent by ``_release``."""
        self._mocap_enc = mavlink.MAVLink(None, srcSystem=cfg.mocap_ids[0],
                                      srcComponent=cfg.mocap_ids[1])
        if cfg.mocap_signing_key is not None:
            sign = self._mocap_enc.signing
            sign.secret_key, sign.sign_outgoing = cfg.mocap_signing_key, True
            sign.timestamp, sign.link_id = ticks_at(time.time()), 0
        self.signing = self.face.signing
        """The autopilot's MAVLink signing, shared with every link's encoder and decoders."""
        self.signing.boot(KeyStore(Path(cfg.signing_store) if cfg.signing_store else None))
        if cfg.signing_key is not None:
            self.signing.set_key(cfg.signing_key, ticks_at(time.time()))
        self._sel = selectors.DefaultSelector()
        try:
            self._open_sockets()
        except BaseException:
            self.close()
            raise
        self.booted = not (self.personality.boots_on_first_client and self._tcp is not None
                           and cfg.wait_for_client)
        """Whether the vehicle has booted (sim time runs); False while it waits for a
        first client."""
        self._last_state: FlightState | None = None

    # -- sockets ------------------------------------------------------------------------

    def _bind(self, port: int, kind: int = socket.SOCK_DGRAM) -> socket.socket:
        s = socket.socket(socket.AF_INET, kind)
        if kind == socket.SOCK_STREAM:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((self.config.bind_host, port))
        except OSError as e:
            s.close()
            raise SimError(f"cannot bind {self.config.bind_host}:{port}: {e}") from e
        s.setblocking(False)
        if kind == socket.SOCK_DGRAM:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        return s

    def _open_sockets(self) -> None:
        cfg = self.config
        ids = self.face.ids
        self._links.append(UdpLink("onboard", self._bind(cfg.onboard_port), cfg.onboard_target,
                                 ids))
        self._links.append(UdpLink("gcs", self._bind(cfg.gcs_port), cfg.gcs_target, ids))
        if cfg.tcp_port is not None:
            listener = self._bind(cfg.tcp_port, socket.SOCK_STREAM)
            listener.listen(4)
            self._tcp = TcpLink("tcp", listener, ids)
            self._links.append(self._tcp)
        for i, link in enumerate(self._links):
            link.enc.signing = self.signing.for_link(i)
            if isinstance(link, UdpLink):
                link.dec.signing = link.enc.signing
            self._sel.register(link.sock, selectors.EVENT_READ, ("listen" if link.tcp else
                                                                "udp", i, None))
        self._mocap_sock = self._bind(cfg.mocap_port)
        if cfg.lockstep:
            for link in self._links:
                link.holding = True
        self._sel.register(self._mocap_sock, selectors.EVENT_READ, ("mocap", -1, None))

    @property
    def ports(self) -> dict[str, int]:
        """Bound local ports: onboard, gcs, mocap, and tcp when there is a TCP link."""
        out = {link.name: link.sock.getsockname()[1] for link in self._links}
        if self._mocap_sock is not None:
            out["mocap"] = self._mocap_sock.getsockname()[1]
        return out

    def signature_rejected(self) -> dict[str, int]:
        """Messages each link refused for want of a good signature (unsigned, another
        key, replayed), by link name."""
        return {link.name: self.signing.rejected(i) for i, link in enumerate(self._links)}

    @property
    def gripper_path(self) -> str | None:
        """Where to open the gripper's serial port (the symlink if any, else the pty)."""
        return self.gripper.path if self.gripper is not None else None

    @property
    def t_s(self) -> float:
        """Sim time now, s."""
        return self._k * PHYSICS_DT_S

    def close(self) -> None:
        """Close sockets and the pty (idempotent)."""
        for link in self._links:
            if isinstance(link, TcpLink):
                for c in list(link.clients):
                    with contextlib.suppress(KeyError, ValueError):
                        self._sel.unregister(c.sock)
                    link.drop(c)
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(link.sock)
            link.sock.close()
        self._links = []
        self._tcp = None
        if self._mocap_sock is not None:
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(self._mocap_sock)
            self._mocap_sock.close()
            self._mocap_sock = None
        if self.gripper is not None:
            self.gripper.close()

    # -- running ------------------------------------------------------------------------

    def run(self) -> None:
        """Run until ``stop()``, the duration, or an error; closes everything at the end."""
        try:
            if not self.booted and not self._wait_for_boot():
                return
            if self.config.lockstep:
                self._run_lockstep()
            else:
                self._run_realtime()
        finally:
            self.close()

    def start(self) -> Simulator:
        """Run in a daemon thread; returns self."""
        def target() -> None:
            try:
                self.run()
            except BaseException as e:  # surfaced by stop()/join()
                self._error = e
                log.exception("simulator stopped on an error")

        self._thread = threading.Thread(target=target, name="sav-sitl", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Ask the loop to end and wait for it; re-raises an error the loop died of."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        if self._error is not None:
            err, self._error = self._error, None
            raise err

    def __enter__(self) -> Simulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        """Whether the thread started by ``start()`` is alive."""
        return self._thread is not None and self._thread.is_alive()

    def _done(self) -> bool:
        d = self.config.duration_s
        return self._stop.is_set() or (d is not None and self.t_s >= d - 1e-9)

    def _wait_for_boot(self) -> bool:
        """Block until a first client: a TCP connection, or a datagram on a UDP link
        (left unread for the loop to handle at t = 0). False if stopped first."""
        log.info("waiting for a first client (TCP port %d) before booting",
                 self.ports.get("tcp", 0))
        while not self._stop.is_set():
            for key, _ in self._sel.select(0.1):
                kind, _idx, _ = key.data
                if kind == "listen":
                    self._accept()
                    self.booted = True
                elif kind == "udp":
                    self.booted = True
            if self.booted:
                log.info("first client: booting")
                return True
        return False

    def _run_realtime(self) -> None:
        speed = self.config.speed
        wall0 = time.monotonic()
        while not self._done():
            target = (time.monotonic() - wall0) * speed
            behind = target - self.t_s
            if behind > 0.25 * speed:
                # Cannot keep up: let sim time slip rather than race to catch up.
                wall0 += (behind - 0.05 * speed) / speed
            n = 0
            while self.t_s + PHYSICS_DT_S <= target + 1e-9 and not self._done():
                self._tick()
                n += 1
                if n % CONTROL_EVERY_TICKS == 0:
                    self._read_network(0.0)
            wait = (self.t_s + PHYSICS_DT_S) / speed - (time.monotonic() - wall0)
            self._read_network(max(0.0, wait))

    def _run_lockstep(self) -> None:
        step = self.config.step_s
        _pin_to_one_cpu()
        while not self._done():
            at_step = self.t_s >= self._horizon_s - 1e-9
            if at_step and self.gripper is not None:
                self._gripper_faults(self.t_s)
                # before this step's streams: a client that reads the pty when the streams
                # have come sees the gripper's lines of this step on every run
                self.gripper.poll(self.t_s)
            self._tick_pre()
            if at_step:
                # this step's messages are out: the TIMESYNC requests of the last stop
                # are answered after them, so an answer says "this step is complete"
                deferred, self._deferred_timesync = self._deferred_timesync, []
                for idx, request in deferred:
                    self.face.receive(idx, request, self.t_s)
                self._flush(streams=False)
                self._token_this_stop = False
                if not self._read_until_setpoint():
                    break
                self._horizon_s = self.t_s + step
                if self.gripper is not None:
                    self.gripper.poll(self.t_s)  # what the client wrote before its token
            self._tick_post()

    # -- the tick -----------------------------------------------------------------------

    def _tick(self) -> None:
        self._tick_pre()
        self._tick_post()

    def _gripper_faults(self, t_s: float) -> None:
        """The gripper controller's faults at ``t_s`` (s): unplugged, hung."""
        g = self.gripper
        if g is None:
            return
        f = self.faults
        if f.gripper_unplugged_s is not None and t_s >= f.gripper_unplugged_s and not g.unplugged:
            log.info("t=%.3f gripper unplugged", t_s)
            g.unplug()
        silent = gripper_silent(f, t_s)
        if silent != g.silent:
            log.info("t=%.3f gripper %s", t_s, "hung" if silent else "answering again")
            g.silent = silent

    def _battery_drop(self, t_s: float) -> None:
        """The battery drop under way at ``t_s`` (s): the charge it sets now."""
        drop = self._battery_drops[0]
        if self._battery_drop_from is None:
            self._battery_drop_from = self.plant.battery.remaining
            log.info("t=%.3f battery charge drops to %.0f %% over %.1f s", t_s,
                     100.0 * drop.remaining, drop.over_s)
        charge = drop.charge_at(t_s, self._battery_drop_from)
        if charge is not None and charge < self.plant.battery.remaining:
            self.plant.drop_battery(charge)
        if t_s + 1e-9 >= drop.at_s + drop.over_s:
            self._battery_drops.pop(0)
            self._battery_drop_from = None

    def _tick_pre(self) -> None:
        """At sim time t: mocap samples released now, then the FCU's messages due now."""
        t = self._k * PHYSICS_DT_S
        if t + 1e-9 >= self._mocap_next_s:
            # The array form of the truth is only built for the mocap model (it costs a few
            # us); the control step takes plain floats.
            self._truth = self.plant.state
            self.mocap.observe(t, self._truth)
            self._mocap_next_s = (math.floor(t * self._mocap_rate + 1e-9) + 1) / self._mocap_rate
        for sample in self.mocap.pop_due(t):
            self._send_mocap(sample, t)
        self._flush(streams=True)

    def _tick_post(self) -> None:
        """The control step (if due at t) and one millisecond of physics."""
        plant = self.plant
        if self._k % CONTROL_EVERY_TICKS == 0:
            fcu = self.fcu
            # The plant has not moved since _tick_pre: this is the truth at t.
            p_ned, v_ned, q_ned_frd, w_frd = plant.state_floats
            terrain = plant.terrain
            raised_m = terrain.floor_z_ned_m - terrain.z_ned_at(p_ned[0], p_ned[1])
            self.truth.observe(self._k * PHYSICS_DT_S, p_ned, v_ned, raised_m,
                               lambda: plant.hover_thrust_norm)
            fcu.battery = plant.battery
            self._motor = fcu.control_step(
                self._k * PHYSICS_DT_S, CONTROL_EVERY_TICKS * PHYSICS_DT_S,
                p_ned, v_ned, q_ned_frd, w_frd,
                plant.specific_force_frd_floats, plant.on_ground,
            )
            self._log_changes()
        plant.step(self._motor, PHYSICS_DT_S)
        self._k += 1
        t = self._k * PHYSICS_DT_S
        self.payloads.apply(plant, t)
        if self._has_objects:
            pressure = self.gripper.model.pressure_kpa if self.gripper is not None else 0.0
            for event in self.grasp.step(plant, pressure, t):
                self.grasp_events.append(event)
                log.info("t=%.3f object %s: %s%s", t, event.name, event.outcome.value,
                         f" ({event.reason.value})" if event.reason is not None else "")
        if self.gripper is not None and not self.config.lockstep:
            self._gripper_faults(t)
            self.gripper.poll(t)
        if self._battery_drops and t + 1e-9 >= self._battery_drops[0].at_s:
            self._battery_drop(t)
        self.stats.ticks += 1

    def _log_changes(self) -> None:
        if not log.isEnabledFor(logging.INFO):
            return
        state = self.fcu.flight_state()
        last = self._last_state
        if last is None or state[:2] != last[:2]:
            log.info("t=%.3f mode %s %s%s", self.t_s, state[0],
                     "armed" if state[1] else "disarmed", " FAILSAFE" if state[2] else "")
            self._last_state = state

    def _flush(self, streams: bool) -> None:
        """Send what the flight controller has to say now (replies; streams if asked)."""
        out = self.face.poll(self._k * PHYSICS_DT_S, streams=streams)
        if not out:
            return
        links = self._links
        stats = self.stats
        info = log.isEnabledFor(logging.INFO)
        for idx, msg in out:
            if info and idx == 0 and msg.get_type() == "STATUSTEXT":
                log.info("t=%.3f STATUSTEXT %s", self.t_s, msg.text)
            link = links[idx]
            if not link.has_peer:
                continue
            try:
                data = link.encode(msg)
                if link.name in FAULTED_LINKS and msg.get_type() != "TIMESYNC":
                    faulted = self.link_faults.outbound(self.t_s, data)
                    if faulted is None:
                        continue
                    data = faulted
                link.send(data)
                stats.messages_out += 1
            except OSError:
                stats.send_errors += 1

    def _beacon(self) -> None:
        """Send a heartbeat of the current sim time on every link that has a peer."""
        msg = self.face.heartbeat(self.t_s)
        if msg is None:
            return
        for link in self._links:
            if link.has_peer:
                with contextlib.suppress(OSError):
                    link.send(link.encode(msg))

    def _send_mocap(self, s: MocapSample, t_s: float) -> None:
        target = self.config.mocap_target
        if target is None or self._mocap_sock is None:
            return
        mp = self.mocap.params
        nan = math.nan
        q = s.q_ned_frd.tolist()
        x, y, z = s.p_ned.tolist()
        cov, vel_cov = self._mocap_covariances(mp.pos_noise_std_m, mp.att_noise_std_rad)
        t_us = round(s.t_sample_s * 1e6)
        msgs = (
            mavlink.MAVLink_att_pos_mocap_message(t_us, q, x, y, z, cov),
            mavlink.MAVLink_odometry_message(
                t_us, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, x, y, z, q,
                nan, nan, nan, nan, nan, nan, cov, vel_cov, 0,
                mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100,
            ),
        )
        enc = self._mocap_enc
        sock = self._mocap_sock
        stats = self.stats
        if self.config.lockstep:
            self._mocap_held += [pack(enc, m) for m in msgs]
            stats.mocap_out += len(msgs)
            return
        for m in msgs:
            b = pack(enc, m)
            try:
                sock.sendto(b, target)
                stats.mocap_out += 1
            except OSError:
                stats.send_errors += 1

    @staticmethod
    @functools.lru_cache(maxsize=4)
    def _mocap_covariances(pos_std_m: float, att_std_rad: float
                           ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Pose covariance (21, upper triangle of 6x6; m^2, rad^2) and the ODOMETRY velocity
        covariance (unknown); built once, they are the same for every sample."""
        cov = [0.0] * 21
        cov[0] = cov[6] = cov[11] = pos_std_m ** 2
        cov[15] = cov[18] = cov[20] = att_std_rad ** 2
        return tuple(cov), (math.nan,) + (0.0,) * 20

    # -- receiving ----------------------------------------------------------------------

    def _read_network(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for input and handle all that is there.
        Returns whether a setpoint arrived."""
        got = False
        for key, _ in self._sel.select(timeout_s):
            kind, idx, client = key.data
            if kind == "tcp":
                self._recv_tcp(idx, client)
                continue
            if kind == "listen":
                self._accept()
                continue
            while True:
                r = self._recv_one(idx)
                if r is None:
                    break
                got = got or r
        return self._handle_pending(stop_at_token=False) or got

    def _release(self) -> None:
        """Lock-step: send what is held, mocap first (a client that has read the FCU's
        last message of a step then finds the step's poses waiting: ``_pin_to_one_cpu``)."""
        stats = self.stats
        held, self._mocap_held = self._mocap_held, []
        target = self.config.mocap_target
        if held and target is not None and self._mocap_sock is not None:
            for data in frames_in_datagrams(held):
                try:
                    self._mocap_sock.sendto(data, target)
                except OSError:
                    stats.send_errors += 1
        for link in self._links:
            try:
                link.release()
            except OSError:
                stats.send_errors += 1

    def _read_until_setpoint(self) -> bool:
        """Lock-step wait: send the step held, then handle input in arrival order until
        a step token (True) or a stop request (False); what follows the token waits for
        the next stop. With no token for LOCKSTEP_STALL_S of wall time, it advances
        anyway, one step per step of wall time (the client went quiet: the FCU must
        still act on its own). Replies made while waiting go out as each read is done."""
        self._release()
        try:
            return self._wait_for_token()
        finally:
            self._release()

    def _wait_for_token(self) -> bool:
        if self._handle_pending(stop_at_token=True):
            self._stalled = False
            return True
        waited_from = time.monotonic()
        stalled = self._stalled
        beacon_s = waited_from  # the heartbeat of this time step went out already
        while not self._stop.is_set():
            now = time.monotonic()
            if self.stats.setpoints == 0 and now - beacon_s >= 1.0:
                # Waiting for a first client, which can only answer (a udpin peer) once
                # it has heard us: repeat the heartbeat once a wall second, as PX4 does.
                beacon_s = now
                self._beacon()
                self._release()
            if stalled and now - waited_from >= self.config.step_s:
                return True
            # Before the first token nothing is lost by waiting: a run starts the same
            # way however late its client comes.
            quiet = self.stats.setpoints > 0 and now - waited_from >= LOCKSTEP_STALL_S
            if not stalled and quiet:
                self._stalled = stalled = True
                log.info("t=%.3f lock-step: no step token for %.1f s, running at real time",
                         self.t_s, LOCKSTEP_STALL_S)
                return True
            for key, _ in self._sel.select(self.config.step_s if stalled else 0.1):
                kind, idx, client = key.data
                if kind == "listen":
                    self._accept()
                    continue
                if kind == "tcp":
                    self._recv_tcp(idx, client)
                    if self._handle_pending(stop_at_token=True):
                        self._stalled = False
                        return True
                    continue
                while True:
                    r = self._recv_one(idx)
                    if r is None:
                        break
                    if r:
                        self._stalled = False
                        return True
            self._release()
        return False

    def _accept(self) -> None:
        """Take a new TCP client (a second one may join; each has its own parser)."""
        tcp = self._tcp
        if tcp is None:
            return
        try:
            sock, addr = tcp.sock.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        client = TcpClient(sock, (addr[0], addr[1]))
        client.dec.signing = tcp.enc.signing
        tcp.clients.append(client)
        self._sel.register(sock, selectors.EVENT_READ, ("tcp", self._links.index(tcp), client))
        self.stats.tcp_clients += 1
        log.info("t=%.3f TCP client %s:%d connected", self.t_s, addr[0], addr[1])

    def _recv_tcp(self, idx: int, client: TcpClient) -> None:
        """Read what a TCP client sent; complete messages join the pending queue (one
        stream parser per client, so a message may span reads)."""
        tcp = self._tcp
        if tcp is None:
            return
        try:
            data = client.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(client.sock)
            tcp.drop(client)
            log.info("t=%.3f TCP client %s:%d left", self.t_s, *client.addr)
            return
        try:
            msgs = client.dec.parse_buffer(data) or []
        except Exception:  # pymavlink raises assorted errors on garbage
            msgs = []
            client.dec = mavlink.MAVLink(None)
            client.dec.robust_parsing = True
            client.dec.signing = tcp.enc.signing
        st = self.stats
        for m in msgs:
            if isinstance(m, mavlink.MAVLink_bad_data):
                if m.reason != SIGNATURE_REFUSED:  # counted by the link's signing
                    st.bad_by_link[tcp.name] = st.bad_by_link.get(tcp.name, 0) + 1
                continue
            if isinstance(m, mavlink.MAVLink_unknown):
                continue
            self._pending.append((idx, m))

    def _handle_pending(self, stop_at_token: bool) -> bool:
        """Handle queued stream messages in order; with ``stop_at_token``, stop after the
        first step token. Returns whether a token was handled."""
        got = False
        pending = self._pending
        while pending:
            idx, m = pending.popleft()
            if self._take(idx, m):
                got = True
            self._flush(streams=False)
            if got and stop_at_token and not (pending and self._rides(*pending[0])):
                break
        return got

    def _rides(self, idx: int, m: Message) -> bool:
        """A TIMESYNC request right after a setpoint on its link: part of that step."""
        return idx in self._after_setpoint and is_timesync_request(m)

    def _recv_one(self, idx: int) -> bool | None:
        """Read and handle one datagram from link ``idx`` (-1: mocap socket).
        None if nothing was there; else whether it carried a setpoint."""
        if idx < 0:
            if self._mocap_sock is None:
                return None
            try:
                self._mocap_sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return None
            except OSError:
                return False
            return False
        if idx >= len(self._links):
            return None
        link = self._links[idx]
        assert isinstance(link, UdpLink)
        try:
            data, addr = link.sock.recvfrom(65535)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:
            return False
        st = self.stats
        st.datagrams_in += 1
        msgs, clean = link.decode(data)
        if not clean:
            st.datagrams_bad += 1
            st.bad_by_link[link.name] = st.bad_by_link.get(link.name, 0) + 1
        if not link.learnt and msgs:
            # The peer is whoever first sent something that decodes (not noise).
            link.peer = (addr[0], addr[1])
            link.learnt = True
        setpoint = False
        for m in msgs:
            setpoint = self._take(idx, m) or setpoint
        self._flush(streams=False)
        return setpoint

    def _take(self, idx: int, m: Message) -> bool:
        """Hand a message from link ``idx`` to the flight controller; whether it was a
        step token. In lock-step a TIMESYNC token is answered once the step it starts
        has been sent (``_run_lockstep``): its answer then says "this step is complete",
        and a client ticking on it sees the same data every run (answered now, it would
        race with the step's streams). A TIMESYNC request right after a setpoint rides
        with it, so that a client flying can tick on the answers too: not a second token,
        and answered once the setpoint's step has been sent (now, if it comes in after
        that, as a TCP stream may split them)."""
        self.stats.messages_in += 1
        token = is_step_token(m)
        if self.config.lockstep and is_timesync_request(m):
            riding = self._rides(idx, m)
            token = not riding
            if riding and not self._token_this_stop:
                self.face.receive(idx, m, self.t_s)
            else:
                self._deferred_timesync.append((idx, m))
        elif not (self._links[idx].name in FAULTED_LINKS and m.get_type() != "TIMESYNC"
                  and self.link_faults.lose_inbound(self.t_s)):
            self.face.receive(idx, m, self.t_s)
        if m.get_type() in SETPOINT_TYPES:
            self._after_setpoint.add(idx)
        else:
            self._after_setpoint.discard(idx)
        if token:
            self.stats.setpoints += 1
            self._token_this_stop = True
        return token
