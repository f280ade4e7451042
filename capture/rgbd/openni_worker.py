"""Child process that runs libOpenNI2 and streams RGB-D frames to its parent on stdout.

libOpenNI2 2.2.0.33 segfaults now and then while closing devices (playback
and DummyDevice alike, in ``oniDeviceClose`` or at exit), so Waldo never lets
it live in the main process.  This worker opens one device, writes frames,
and leaves with ``os._exit`` without closing anything.

Wire format (stdout, binary, little-endian):

1. One JSON line: ``{"ok": true, "n_frames", "width", "height", "fov": [h, v] or null,
   "registered", "has_depth", "has_color"}`` or ``{"ok": false, "error": "..."}``.
2. Per frame: ``b"WFRM"``, u32 index, i64 timestamp (microseconds, as libOpenNI2
   reports it), then depth (H*W u16) and colour (H*W*3 u8); a missing stream is zeros.
3. ``b"WEND"``, u32 status (0 all frames, 1 the player stalled), u32 frames sent.

Run as ``python -m waldo.capture.rgbd.openni_worker (--file PATH | --uri URI | --any) [--frames N]``.
"""
from __future__ import annotations

import argparse
import ctypes
import json
import os
import struct
import sys

FRAME = struct.Struct("<4sIq")
END = struct.Struct("<4sII")
U32_MAX = 2**32 - 1


def _image(frame, bpp):
    import numpy as np
    buf = np.ctypeslib.as_array(ctypes.cast(frame.data, ctypes.POINTER(ctypes.c_uint8)), shape=(frame.dataSize,))
    rows = buf.reshape(frame.height, frame.stride)[:, :frame.width * bpp]
    return rows.copy().view("<u2").reshape(frame.height, frame.width) if bpp == 2 else \
        rows.reshape(frame.height, frame.width, 3).copy()


def _read(oni, stream, bpp, timeout_s):
    if stream is None:
        return None
    if oni.wait_for_any_stream([stream], timeout_s) is None:
        return "timeout"
    f = stream.read_frame()
    return _image(f, bpp), int(f.timestamp)      # frames are never released: see module docstring


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--file")
    g.add_argument("--uri")
    g.add_argument("--any", action="store_true")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--timeout", type=float, default=2.0)
    ap.add_argument("--no-registration", action="store_true")
    a = ap.parse_args(argv)
    out = sys.stdout.buffer

    def finish(obj=None, status=None, sent=0):
        try:
            if obj is not None:
                out.write(json.dumps(obj).encode() + b"\n")
            if status is not None:
                out.write(END.pack(b"WEND", status, sent))
            out.flush()
        except BrokenPipeError:
            pass
        os._exit(0)

    try:
        import numpy as np
        from waldo.capture.rgbd.openni_runtime import error_text, openni2
        oni = openni2()
        c = oni.c_api
        if a.file:
            dev = oni.Device.open_file(a.file.encode())
            dev.playback.set_speed(-1.0)          # manual: one frame per read, deterministic
            dev.playback.set_repeat_enabled(False)
        else:
            dev = oni.Device.open_any() if a.any else oni.Device(a.uri.encode())
        registered = False
        if not a.file and not a.no_registration:
            mode = c.OniImageRegistrationMode.ONI_IMAGE_REGISTRATION_DEPTH_TO_COLOR
            try:
                if dev.is_image_registration_mode_supported(mode):
                    dev.set_image_registration_mode(mode)
                    registered = True
            except Exception:
                registered = False
            try:
                dev.set_depth_color_sync_enabled(True)
            except Exception:
                pass
        ds = dev.create_depth_stream() if dev.has_sensor(c.OniSensorType.ONI_SENSOR_DEPTH) else None
        cs = dev.create_color_stream() if dev.has_sensor(c.OniSensorType.ONI_SENSOR_COLOR) else None
        if ds is None and cs is None:
            finish({"ok": False, "error": "the device has neither a depth nor a colour stream"})
        ref = ds or cs
        vm = ref.get_video_mode()
        w, h = vm.resolutionX, vm.resolutionY
        try:
            fov = [ref.get_horizontal_fov(), ref.get_vertical_fov()]
        except Exception:
            fov = None
        n = int(dev.playback.get_number_of_frames(ref)) if a.file else -1
        for s in (ds, cs):
            if s is not None:
                s.start()
    except Exception as e:
        finish({"ok": False, "error": error_text(e) if "error_text" in dir() else str(e)})
    finish_header = {"ok": True, "n_frames": n, "width": w, "height": h, "fov": fov, "registered": registered,
                     "has_depth": ds is not None, "has_color": cs is not None}
    try:
        out.write(json.dumps(finish_header).encode() + b"\n")
        unknown = n < 0 or n >= U32_MAX
        limit = a.frames if a.frames is not None else (None if unknown else n)
        sent = 0
        while limit is None or sent < limit:
            d = _read(oni, ds, 2, a.timeout)
            col = _read(oni, cs, 3, a.timeout)
            if d == "timeout" or col == "timeout":
                finish(status=1, sent=sent)
            depth = d[0] if d else np.zeros((h, w), np.uint16)
            color = col[0] if col else np.zeros((h, w, 3), np.uint8)
            if color.shape[:2] != depth.shape:
                import cv2
                color = cv2.resize(color, (depth.shape[1], depth.shape[0]), interpolation=cv2.INTER_AREA)
            out.write(FRAME.pack(b"WFRM", sent, (d or col)[1]))
            out.write(np.ascontiguousarray(depth, dtype="<u2").tobytes())
            out.write(np.ascontiguousarray(color, dtype=np.uint8).tobytes())
            out.flush()
            sent += 1
        finish(status=0, sent=sent)
    except BrokenPipeError:
        os._exit(0)


if __name__ == "__main__":
    main()
