"""Wi-Fi transport: UDP beacon discovery (port 3015) and the TCP unlock handshake (port 5555)."""
from __future__ import annotations

import re
import socket
import time
from dataclasses import dataclass

from .transport import NoBrick, StreamTransport

BEACON_PORT = 3015
_BEACON = re.compile(r"Serial-Number: ([0-9A-Fa-f]{12})\s*\nPort: (\d{1,5})\s*\nName: (\S{1,64})\s*\n"
                     r"Protocol: (\w{1,16})")


@dataclass(frozen=True)
class Beacon:
    """A brick that announced itself."""
    serial: str     # 12 hex digits, lower case
    address: str
    port: int
    name: str
    protocol: str


def parse_beacon(data, address):
    """A :class:`Beacon` from one datagram, or ``None`` if it is not an EV3 beacon."""
    m = _BEACON.search(data.decode("ascii", "replace"))
    if not m or not 1 <= int(m.group(2)) <= 65535:
        return None
    return Beacon(m.group(1).lower(), address, int(m.group(2)), m.group(3), m.group(4))


def discover(timeout_s=3.0, beacon_port=BEACON_PORT, listen="", first=False):
    """Listen for brick beacons.

    Parameters
    ----------
    timeout_s : float
        Seconds to listen.
    beacon_port : int
        UDP port the bricks broadcast to (3015).
    listen : str
        Local address to bind; "" receives LAN broadcasts, "127.0.0.1" only the simulator.
    first : bool
        Return as soon as one brick is heard.

    Returns
    -------
    list of Beacon
        One per serial number, in the order heard.
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((listen, beacon_port))
    except OSError as e:
        sock.close()
        raise NoBrick(f"cannot listen for brick beacons on UDP port {beacon_port}: {e.strerror}") from None
    found = {}
    deadline = time.monotonic() + timeout_s
    try:
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            sock.settimeout(remaining)
            try:
                data, (addr, _) = sock.recvfrom(1024)
            except socket.timeout:
                break
            b = parse_beacon(data, addr)
            if b and b.serial not in found:
                found[b.serial] = b
                if first:
                    break
    finally:
        sock.close()
    return list(found.values())


def connect(address, port, serial, timeout_s=2.0):
    """Open the Wi-Fi connection to a brick: UDP hello, TCP connect, unlock.

    Parameters
    ----------
    address : str
    port : int
        The brick's TCP port (5555, as its beacon says).
    serial : str
        The brick's serial number (12 hex digits), sent in the unlock request.
    timeout_s : float

    Raises
    ------
    NoBrick
        If nothing answers or the brick refuses the unlock.
    """
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        udp.sendto(b" ", (address, port))
    except OSError:
        pass
    finally:
        udp.close()
    try:
        sock = socket.create_connection((address, port), timeout=timeout_s)
    except OSError as e:
        raise NoBrick(f"no EV3 brick answers at {address}:{port} ({e.strerror or e})") from None
    try:
        sock.sendall(f"GET /target?sn={serial}VMTP1.0\nProtocol: EV3".encode("ascii"))
        reply = b""
        while b"\r\n\r\n" not in reply and len(reply) < 64:
            chunk = sock.recv(64)
            if not chunk:
                break
            reply += chunk
    except OSError as e:
        sock.close()
        raise NoBrick(f"the brick at {address}:{port} did not finish the unlock ({e.strerror or e})") from None
    if not reply.startswith(b"Accept:EV340"):
        sock.close()
        raise NoBrick(f"the brick at {address}:{port} refused the connection (serial {serial}?)")
    sock.settimeout(None)
    return StreamTransport(sock, f"wifi {address}:{port}")
