"""Open a brick from what the user typed: ``usb``, ``usb:SERIAL``, ``wifi``, ``wifi:HOST``, ``bt:MAC``, ``auto``."""
from __future__ import annotations

from . import bluetooth, usb, wifi
from .client import Client
from .transport import NoBrick


def open_brick(spec="auto", timeout_s=3.0, beacon_port=wifi.BEACON_PORT, listen="", usb_finder=None,
               reply_timeout_s=0.25):
    """Connect to one brick and return a :class:`Client`.

    Parameters
    ----------
    spec : str
        ``auto`` (USB, then Wi-Fi), ``usb[:SERIAL]``, ``wifi[:HOST]`` (found by
        its beacon), ``wifi:HOST:PORT:SERIAL`` (no beacon needed), ``bt:MAC``.
    timeout_s : float
        Seconds to listen for Wi-Fi beacons.
    beacon_port : int
        UDP port of the beacons (3015).
    listen : str
        Address to listen on for beacons ("" = all, needed for real bricks).

    Raises
    ------
    NoBrick
        One sentence saying what was tried.
    """
    kind, _, rest = spec.partition(":")
    kind = kind.lower()
    if kind == "auto":
        try:
            return Client(usb.connect(finder=usb_finder), reply_timeout_s)
        except usb.UsbPermission:
            raise
        except NoBrick:
            pass
        try:
            return open_brick("wifi", timeout_s, beacon_port, listen, reply_timeout_s=reply_timeout_s)
        except NoBrick:
            raise NoBrick("no EV3 brick found on USB or Wi-Fi "
                          f"(listened {timeout_s:g} s for beacons on UDP {beacon_port})") from None
    if kind == "usb":
        return Client(usb.connect(rest or None, finder=usb_finder), reply_timeout_s)
    if kind in ("bt", "bluetooth"):
        if not rest:
            raise NoBrick("give the brick's Bluetooth address: bt:00:16:53:xx:xx:xx")
        return Client(bluetooth.connect(rest), reply_timeout_s)
    if kind == "wifi":
        parts = rest.split(":") if rest else []
        if len(parts) == 3:
            host, port, serial = parts
            if not port.isdigit() or not 0 < int(port) <= 65535:
                raise NoBrick(f"--brick {spec}: the port {port!r} is not a port number (1 to 65535)")
            return Client(wifi.connect(host, int(port), serial), reply_timeout_s)
        host = parts[0] if parts else None
        for b in wifi.discover(timeout_s, beacon_port, listen, first=host is None):
            if host is None or b.address == host:
                return Client(wifi.connect(b.address, b.port, b.serial), reply_timeout_s)
        where = f" from {host}" if host else ""
        raise NoBrick(f"no EV3 brick beacon{where} heard on UDP {beacon_port} within {timeout_s:g} s")
    raise NoBrick(f"unknown brick address {spec!r}; use auto, usb[:SERIAL], wifi[:HOST], "
                  "wifi:HOST:PORT:SERIAL or bt:MAC")
