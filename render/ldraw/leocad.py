"""LeoCAD 21.06 as an independent LDraw reader: headless pictures and Wavefront export.

LeoCAD needs a display: it runs under ``xvfb-run -a`` (``QT_QPA_PLATFORM=offscreen``
cannot create its GL context).  A part LeoCAD cannot find is drawn and exported as a
plain box without any error, so resolve every file with :class:`.library.Library` first.

Frame of LeoCAD's ``.obj`` export (measured on LeoCAD 21.06): coordinates stay in LDU
and are LeoCAD's own z-up frame, ``(x, y, z)_obj = (x, z, -y)_LDraw``; see
:data:`OBJ_FROM_LDRAW`.  Each placed part is one ``g PieceNNN`` group, in file order.
"""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

OBJ_FROM_LDRAW = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])   # obj = M @ ldraw (LDU)
TIMEOUT_S = 120


class LeoCADError(RuntimeError):
    """LeoCAD ran but did not produce the file it was asked for (the message has its output)."""


def leocad_available():
    """True when both ``leocad`` and ``xvfb-run`` are on PATH."""
    return shutil.which("leocad") is not None and shutil.which("xvfb-run") is not None


def _library(lib):
    if lib is None:
        from .library import find_library
        return str(find_library())
    return str(getattr(lib, "root", lib))


def _run(args, out, lib):
    out = Path(out)
    if out.exists():
        out.unlink()
    env = dict(os.environ)
    env.setdefault("XDG_RUNTIME_DIR", "/tmp")
    cmd = ["xvfb-run", "-a", "leocad", "-l", _library(lib)] + [str(a) for a in args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT_S, env=env, stdin=subprocess.DEVNULL)
    if not out.is_file():
        raise LeoCADError(f"leocad wrote no {out.name} (exit {p.returncode}): {(p.stdout + p.stderr).strip()[-500:]}")
    return out


def leocad_render(model_path, png, step=None, width=640, height=480, lib=None, extra=()):
    """Picture of ``model_path`` (.ldr/.mpd) by LeoCAD -> ``png``.

    ``step``: 1-based build step to show (LeoCAD's ``-f K -t K``; None: the whole model).
    ``lib``: a :class:`.library.Library` or folder (default :func:`.library.find_library`);
    ``extra``: more LeoCAD options (e.g. ``["--viewpoint", "front"]``).
    LeoCAD names the picture of step K ``<stem>K.<ext>`` when a range is given; the file
    returned is the one written.
    """
    png = Path(png)
    args = ["-i", png, "-w", int(width), "-h", int(height)] + list(extra)
    if step is not None:
        args += ["-f", int(step), "-t", int(step)]
    args.append(model_path)
    try:
        return _run(args, png, lib)
    except LeoCADError:
        if step is None:
            raise
        hits = sorted(png.parent.glob(f"{png.stem}*{png.suffix}"))
        if not hits:
            raise
        return hits[-1]


def leocad_export_obj(model_path, obj_path=None, lib=None, png=None, step=None, width=640, height=480):
    """Export ``model_path`` with LeoCAD to Wavefront and read it back.

    Returns one ``(group name, material, bbox_min, bbox_max)`` per placed part, in file order,
    the boxes in LDraw's frame and LDU (LeoCAD's frame mapped back by :data:`OBJ_FROM_LDRAW`).
    ``png``: also save a picture (of 1-based ``step``, or the whole model) in the same LeoCAD run.
    """
    model_path = Path(model_path)
    obj = Path(obj_path) if obj_path is not None else model_path.with_suffix(".leocad.obj")
    args = ["-obj", obj]
    if png is not None:
        args += ["-i", png, "-w", int(width), "-h", int(height)]
        if step is not None:
            args += ["-f", int(step), "-t", int(step)]
    _run(args + [model_path], obj, lib)
    if png is not None and not Path(png).is_file():
        raise LeoCADError(f"leocad wrote no {Path(png).name}")
    return read_obj_boxes(obj)


def read_obj_boxes(obj):
    """The per-group boxes of a LeoCAD .obj (see :func:`leocad_export_obj`)."""
    verts, groups = [], []          # groups: [name, material, [vertex indices]]
    for line in Path(obj).read_text(errors="replace").splitlines():
        if line.startswith("v "):
            verts.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("g "):
            groups.append([line.split(None, 1)[1].strip(), None, []])
        elif line.startswith("usemtl ") and groups and groups[-1][1] is None:
            groups[-1][1] = line.split(None, 1)[1].strip()
        elif line.startswith("f ") and groups:
            for t in line.split()[1:]:
                i = int(t.split("/")[0])
                groups[-1][2].append(i - 1 if i > 0 else len(verts) + i)
    V = np.asarray(verts, float).reshape(-1, 3) @ OBJ_FROM_LDRAW      # row-vector form of M.T @ v
    out = []
    for name, mat, idx in groups:
        if not idx:
            continue
        p = V[np.asarray(idx)]
        out.append((name, mat, p.min(0), p.max(0)))
    return out
