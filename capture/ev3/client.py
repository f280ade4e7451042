"""Direct-command client: port inventory, one-command reads of the whole kit, motor hold/move.

>>> brick = Client(wifi.connect("192.168.0.10", 5555, "0016535f1234"))
>>> ports = brick.inventory()
>>> plan = brick.plan(ports)
>>> plan.decode(brick.call(plan.ops, plan.global_size))   # {"A": 12.0, "1": 0.31, ...}
"""
from __future__ import annotations

import math
import struct
import time
from collections import Counter
from dataclasses import dataclass

from . import opcodes as op
from . import wire
from .devices import kind_of, type_label
from .wire import gv, lc


@dataclass(frozen=True)
class PortInfo:
    """What is plugged into one port."""
    port: str          # "A".."D", "1".."4"
    type_id: int       # EV3 device type (126 = nothing)
    mode: int

    @property
    def kind(self):
        return kind_of(self.type_id)

    @property
    def connected(self):
        return self.type_id not in (op.TYPE_NONE, op.TYPE_PORT_ERROR, 0)

    @property
    def label(self):
        return type_label(self.type_id)


@dataclass(frozen=True)
class ReadPlan:
    """One direct command that reads every connected motor and sensor, and checks what is plugged in.

    Attributes
    ----------
    ops : bytes
    global_size : int
        Bytes of reply memory: 4 per value slot, then 2 (type, mode) per checked port.
    ports : tuple of str
        Port read at each 4-byte slot.
    types : tuple of int
        The EV3 device type each port must hold for its reading to count (the
        same command reads the type back: ``opInput_Device GET_TYPEMODE``).
    """
    ops: bytes
    global_size: int
    ports: tuple
    _struct: struct.Struct
    _scales: tuple
    types: tuple = ()

    def decode_checked(self, body):
        """``(values, found)``: port -> value in element units, and port -> the device type found there.

        A value is ``None`` for a NaN or impossible reading (beyond ±2³¹, no EV3
        device gives that) and for a port that no longer holds the device of
        :attr:`types` (``found`` then says what it holds).
        """
        out = {}
        n = 4 * len(self.ports)
        found = {p: body[n + 2 * i] for i, p in enumerate(self.ports)} if self.types else {}
        for i, (port, raw, scale) in enumerate(zip(self.ports, self._struct.unpack(body[:n]), self._scales)):
            v = float(raw) * scale
            ok = -_LIMIT <= v <= _LIMIT and (not self.types or found[port] == self.types[i])
            out[port] = v if ok else None
        return out, found

    def decode(self, body):
        """Port -> value in element units; ``None`` for a NaN reading or a device that changed."""
        return self.decode_checked(body)[0]


_LIMIT = 2.0 ** 31


class Client:
    """Talks direct commands to one brick over a transport.

    Parameters
    ----------
    transport : StreamTransport or UsbTransport
    reply_timeout_s : float
        Seconds to wait for the reply to each command (one deadline per call,
        however many late or foreign replies arrive meanwhile).

    Attributes
    ----------
    rejected : collections.Counter
        Malformed or unusable replies by kind ("garbage", "truncated",
        "wrong_length", "wrong_counter", "error_status"), counted and skipped.
    timeouts : int
        Commands that got no reply in time.
    """

    def __init__(self, transport, reply_timeout_s=0.25):
        self.transport = transport
        self.reply_timeout_s = reply_timeout_s
        self.counter = op.FIRST_COUNTER - 1
        self.rejected = Counter()
        self.timeouts = 0

    @property
    def name(self):
        return self.transport.name

    def close(self):
        self.transport.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------ raw
    def send(self, ops, global_size=0, local_size=0, reply=True):
        """Send one command; returns its counter."""
        self.counter = wire.next_counter(self.counter)
        self.transport.send(wire.build_command(self.counter, ops, global_size, local_size, reply))
        return self.counter

    def call(self, ops, global_size=0, local_size=0):
        """Send one command and return the global memory of its reply.

        Raises
        ------
        wire.ReplyError
            A malformed or error reply (counted in :attr:`rejected`).
        TimeoutError
            No reply in time (counted in :attr:`timeouts`).
        BrickLost
            The connection is gone.
        """
        counter = self.send(ops, global_size, local_size)
        deadline = time.perf_counter() + self.reply_timeout_s      # per call, not per frame received
        while True:
            left = deadline - time.perf_counter()
            try:
                if left <= 0:
                    raise TimeoutError(f"{self.name}: no reply to command {counter} within "
                                       f"{self.reply_timeout_s:.3f} s")
                frame = self.transport.recv_frame(left)
                return wire.parse_reply(frame, counter, global_size)
            except wire.WrongCounter:
                self.rejected["wrong_counter"] += 1     # a late reply: keep waiting for ours, until the deadline
            except TimeoutError:
                self.timeouts += 1
                raise
            except wire.ReplyError as e:
                self.rejected[_KIND[type(e)]] += 1
                self.transport.flush()
                raise

    # ------------------------------------------------------------ inventory
    def inventory(self):
        """Device type and mode on every port, motors A-D then sensors 1-4.

        Returns
        -------
        list of PortInfo
        """
        ops = b"".join(bytes([op.opInput_Device]) + lc(op.GET_TYPEMODE) + lc(0) + lc(op.input_no(p))
                       + gv(2 * i) + gv(2 * i + 1) for i, p in enumerate(op.ALL_PORTS))
        body = self.call(ops, 2 * len(op.ALL_PORTS))
        return [PortInfo(p, body[2 * i], body[2 * i + 1] if body[2 * i + 1] < 128 else body[2 * i + 1] - 256)
                for i, p in enumerate(op.ALL_PORTS)]

    def plan(self, ports, modes=None, check=True):
        """Build the one-command read of every connected element.

        Parameters
        ----------
        ports : list of PortInfo
            From :meth:`inventory` (or the devices a take expects on each port).
        modes : dict, optional
            Sensor port -> Waldo mode name ("angle" or "rate" for a gyro);
            default is each kind's first mode.
        check : bool
            Also read each port's device type in the same command (2 bytes a
            port), so a replugged port is noticed at the next sample.
        """
        modes = modes or {}
        ops, slots, fmt, scales, types = [], [], "<", [], []
        for info in ports:
            kind = info.kind
            if kind is None or kind.element_type is None:
                continue
            off = 4 * len(slots)
            if kind.is_motor:
                ops.append(bytes([op.opOutput_Get_Count]) + lc(0) + lc(op.MOTOR_PORTS.index(info.port)) + gv(off))
                fmt += "i"
                scales.append(1.0)
            else:
                name = modes.get(info.port)
                if name is not None and name not in kind.modes:
                    raise ValueError(f"a {kind.label} has no mode {name!r}; use one of {sorted(kind.modes)}")
                mode = kind.modes[name] if name else next(iter(kind.modes.values()))
                ops.append(bytes([op.opInput_Device]) + lc(op.READY_SI) + lc(0) + lc(op.input_no(info.port))
                           + lc(0) + lc(mode) + lc(1) + gv(off))
                fmt += "f"
                scales.append(kind.to_element(mode, 1.0))
            slots.append(info.port)
            types.append(info.type_id)
        size = 4 * len(slots)
        if check:
            for i, port in enumerate(slots):
                ops.append(bytes([op.opInput_Device]) + lc(op.GET_TYPEMODE) + lc(0) + lc(op.input_no(port))
                           + gv(size + 2 * i) + gv(size + 2 * i + 1))
            size += 2 * len(slots)
        return ReadPlan(b"".join(ops), size, tuple(slots), struct.Struct(fmt), tuple(scales),
                        tuple(types) if check else ())

    def read(self, plan):
        """One round trip: port -> value in element units."""
        return plan.decode(self.call(plan.ops, plan.global_size))

    # ------------------------------------------------------------ motors
    def tacho(self, port):
        """Tacho count of one motor port (degrees)."""
        body = self.call(bytes([op.opOutput_Get_Count]) + lc(0) + lc(op.MOTOR_PORTS.index(port)) + gv(0), 4)
        return struct.unpack("<i", body)[0]

    def hold(self, ports):
        """Brake the motors on ``ports`` where they are (locks the prop in its pose)."""
        self.call(bytes([op.opOutput_Stop]) + lc(0) + lc(_mask(ports)) + lc(1))

    def release(self, ports):
        """Let the motors on ``ports`` turn freely again."""
        self.call(bytes([op.opOutput_Stop]) + lc(0) + lc(_mask(ports)) + lc(0))

    def busy(self, ports):
        """True while any motor on ``ports`` is still moving under command."""
        return bool(self.call(bytes([op.opOutput_Test]) + lc(0) + lc(_mask(ports)) + gv(0), 1)[0])

    def move_to(self, port, position_deg, speed_pct=30, brake=True):
        """Turn one motor to a tacho position (degrees) and hold it there (``brake``).

        Two round trips: read the count, then one ``opOutput_Step_Speed`` for
        the difference.  Returns immediately; poll :meth:`busy` to wait.
        """
        delta = int(round(position_deg)) - self.tacho(port)
        self.step_many({port: (delta, speed_pct)}, brake)
        return delta

    def step_many(self, steps, brake=True):
        """Start several motors in one command: ``steps`` maps a port to ``(degrees, speed_pct)``.

        ``degrees`` is signed (the direction), ``speed_pct`` 1..100 of the rated speed.  Each
        port gets ``opOutput_Reset`` + ``opOutput_Step_Speed`` + ``opOutput_Start``; a port whose
        degrees round to 0 is held (``brake``) or released instead, since a step of 0 degrees
        would run the motor without end.  Returns the number of ports (immediately: poll
        :meth:`busy` to wait).
        """
        ops = []
        for port, (degrees, speed_pct) in steps.items():
            if not 1 <= abs(int(speed_pct)) <= 100:
                raise ValueError("speed_pct must be 1..100")
            n = int(round(degrees))
            m = lc(_mask([port]))
            if n == 0:
                ops.append(bytes([op.opOutput_Stop]) + lc(0) + m + lc(1 if brake else 0))
                continue
            speed = abs(int(speed_pct)) * (1 if n > 0 else -1)
            ops.append(bytes([op.opOutput_Reset]) + lc(0) + m
                       + bytes([op.opOutput_Step_Speed]) + lc(0) + m + lc(speed) + lc(0) + lc(abs(n)) + lc(0)
                       + lc(1 if brake else 0)
                       + bytes([op.opOutput_Start]) + lc(0) + m)
        if ops:
            self.call(b"".join(ops))
        return len(ops)


def _mask(ports):
    mask = 0
    for p in ports:
        mask |= op.motor_bit(p)
    return mask


_KIND = {wire.Garbage: "garbage", wire.Truncated: "truncated", wire.WrongLength: "wrong_length",
         wire.WrongCounter: "wrong_counter", wire.ErrorStatus: "error_status", wire.ReplyError: "garbage"}
