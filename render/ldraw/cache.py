"""On-disk cache of flattened parts: one ``.npz`` per part (no pickles), under
``$XDG_CACHE_HOME/waldo/ldraw`` (default ``~/.cache/waldo/ldraw``; ``WALDO_LDRAW_CACHE``
overrides it, ``WALDO_LDRAW_CACHE=off`` turns it off).

A file is named by a hash of the library's path, the part's name, the part file's and
``LDConfig.ldr``'s modification times and :data:`VERSION` (raise it whenever flattening or
connection finding changes).  A library updated as a whole (a new ldraw-parts release)
changes those times; a sub-file edited by hand in place is not noticed: clear the folder.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

VERSION = 2
_CONN_FLOATS = 13      # position, axis, start, end, length


def folder():
    """The cache folder, or None when the cache is off."""
    env = os.environ.get("WALDO_LDRAW_CACHE")
    if env is not None and env.lower() in ("off", "0", "none", ""):
        return None
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "waldo" / "ldraw"


def key(root, name, path):
    """The cache file name of part ``name`` read from ``path`` in the library at ``root``."""
    stamp = [str(Path(root).resolve()), name, str(os.stat(path).st_mtime_ns),
             str(os.stat(Path(root) / "LDConfig.ldr").st_mtime_ns), str(VERSION)]
    return hashlib.sha1("\0".join(stamp).encode()).hexdigest() + ".npz"


def save(file, part):
    """Write a :class:`.library.Part` to ``file`` (atomically: a temporary file renamed)."""
    file = Path(file)
    file.parent.mkdir(parents=True, exist_ok=True)
    cf = np.array([list(c.position) + list(c.axis) + list(c.start) + list(c.end) + [c.length]
                   for c in part.connections], float).reshape(-1, _CONN_FLOATS)
    tmp = file.with_name(f".{file.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, triangles=part.triangles, colours=part.colours, normals=part.normals,
                 certified=part.certified, edges=part.edges, edge_colours=part.edge_colours, bbox=part.bbox,
                 conn_floats=cf, conn_kinds=np.array([c.kind for c in part.connections], dtype="U8"),
                 conn_prims=np.array([" ".join(c.primitives) for c in part.connections], dtype="U200"),
                 missing=np.array(sorted(part.missing), dtype="U200"),
                 meta=np.array([part.name, part.title], dtype="U200"))
    os.replace(tmp, file)


def load(file, part_cls, conn_cls):
    """Read a part written by :func:`save`; None when the file is absent or unreadable."""
    try:
        with np.load(file, allow_pickle=False) as z:
            cf = z["conn_floats"]
            conns = [conn_cls(str(k), tuple(f[0:3]), tuple(f[3:6]), tuple(f[6:9]), tuple(f[9:12]), float(f[12]),
                              tuple(str(p).split()))
                     for k, f, p in zip(z["conn_kinds"], cf, z["conn_prims"])]
            name, title = (str(s) for s in z["meta"])
            return part_cls(name, title, z["triangles"], z["colours"], z["normals"], z["certified"], z["edges"],
                            z["edge_colours"], z["bbox"], conns, frozenset(str(m) for m in z["missing"]))
    except (OSError, KeyError, ValueError):
        return None
