"""What both personalities' MAVLink faces share: whom a message is for, and the outbox.

A face (``sitl.px4.face``, ``sitl.ardupilot.face``) turns received messages into the
flight controller's actions and queues what it sends, per link, for the simulator to
send; the addressing and the queue are the same for PX4 and ArduCopter.
"""

from __future__ import annotations

from collections.abc import Sized
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mav

Message = Any


class _Ids(Protocol):
    @property
    def system_id(self) -> int: ...

    @property
    def component_id(self) -> int: ...


class FaceOutbox:
    """Addressing and the outgoing queue; the face sets ``config`` (its ids), ``streams``
    (one per link) and ``_out`` in its ``__init__``."""

    config: _Ids
    streams: Sized
    _out: list[tuple[int, Message]]

    def _for_us(self, target_system: int, target_component: int) -> bool:
        c = self.config
        return target_system in (0, c.system_id) and target_component in (0, c.component_id)

    def _send(self, link: int, msg: Message) -> None:
        self._out.append((link, msg))

    def _broadcast(self, msg: Message) -> None:
        for i in range(len(self.streams)):
            self._out.append((i, msg))

    def _ack(self, link: int, req: Message, command: int, result: int) -> None:
        self._send(link, mav.MAVLink_command_ack_message(
            command, int(result), 0, 0, req.get_srcSystem(), req.get_srcComponent()))
