"""A pyusb-shaped EV3 for tests: the USB transport talks to a :class:`SimBrick` through it.

It raises pyusb's own ``USBError`` / ``USBTimeoutError`` and returns 1024-byte
reports (reply + zero padding) as the brick's HID interface does.
"""
from __future__ import annotations

import array
import errno
import threading
import time

import usb.core

from ..usb import PRODUCT_ID, REPORT, VENDOR_ID, EP_IN, EP_OUT
from ..timing import wait_until


class FakeUsbDevice:
    """One simulated brick on the fake bus."""

    idVendor = VENDOR_ID
    idProduct = PRODUCT_ID

    def __init__(self, brick, bus):
        self.brick = brick
        self.bus = bus
        self.serial_number = brick.serial
        self._queue = []            # (time received, command) not handled yet
        self._ready = []            # delivered reports waiting for read()
        self._cv = threading.Condition()
        self.configured = False
        # a delivery thread holds each reply until its due time, so the reader waits
        # in the kernel (as on real USB) and not spinning in the caller's thread
        threading.Thread(target=self._deliver, daemon=True).start()

    def _check(self):
        if self not in self.bus.devices:
            raise usb.core.USBError("No such device (it may have been disconnected)", errno.ENODEV, errno.ENODEV)
        if self.bus.deny:
            raise usb.core.USBError("Access denied (insufficient permissions)", errno.EACCES, errno.EACCES)

    def _deliver(self):
        """The brick's side: each command written is handled here, in its order, on the brick's own "CPU"
        (not the writer's thread: the client's CPU figures are then the client's alone), and its reply
        held until its due time."""
        while True:
            with self._cv:
                while not self._queue:
                    self._cv.wait(0.5)
                received, data = self._queue.pop(0)
            reply, rec = self.brick.handle(data)
            if rec.get("fault") == "disconnect":
                self.bus.unplug(self)
                with self._cv:
                    self._cv.notify_all()
                continue
            if reply is None:
                continue
            wait_until(received + self.brick.faults.delay())
            with self._cv:
                self._ready.append((received, reply, rec))
                self._cv.notify_all()

    def is_kernel_driver_active(self, interface):
        self._check()
        return False

    def detach_kernel_driver(self, interface):
        self._check()

    def set_configuration(self, *a):
        self._check()
        self.configured = True

    def write(self, endpoint, data, timeout=None):
        self._check()
        if endpoint != EP_OUT:
            raise usb.core.USBError("Invalid endpoint", errno.EINVAL, errno.EINVAL)
        with self._cv:
            self._queue.append((time.perf_counter(), bytes(data)))
            self._cv.notify_all()
        return len(data)

    def read(self, endpoint, size, timeout=None):
        self._check()
        if endpoint != EP_IN:
            raise usb.core.USBError("Invalid endpoint", errno.EINVAL, errno.EINVAL)
        deadline = time.perf_counter() + (timeout or 1000) / 1000.0
        with self._cv:
            while not self._ready:
                rem = deadline - time.perf_counter()
                if rem <= 0:
                    raise usb.core.USBTimeoutError("Operation timed out", errno.ETIMEDOUT, errno.ETIMEDOUT)
                self._cv.wait(rem)
                self._check()
            due, reply, rec = self._ready.pop(0)
        rec["sent"] = time.time()
        if rec.get("fault") == "truncate":      # a short transfer: no padding behind it
            return array.array("B", reply)
        return array.array("B", reply + bytes(max(0, min(size, REPORT) - len(reply))))


class FakeUsbBus:
    """Stands in for ``usb.core.find``: pass ``bus.find`` as the transport's ``finder``."""

    def __init__(self):
        self.devices = []
        self.deny = False            # True: every device answers EACCES (no udev rule)

    def plug(self, brick):
        dev = FakeUsbDevice(brick, self)
        self.devices.append(dev)
        return dev

    def unplug(self, dev=None):
        for d in ([dev] if dev else list(self.devices)):
            if d in self.devices:
                self.devices.remove(d)
                with d._cv:
                    d._cv.notify_all()

    def find(self, find_all=False, idVendor=None, idProduct=None, **kw):
        found = [d for d in self.devices if d.idVendor == idVendor and d.idProduct == idProduct]
        return found if find_all else (found[0] if found else None)
