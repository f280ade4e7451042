"""The LDraw part library on disk: finding it, resolving names, cached parts, models (MPD).

Names resolve case-insensitively, with ``\\`` or ``/``: first among the sub-files of the
MPD document being read, then the document's own folder, then the library's ``p/``,
``parts/`` and ``models/`` (so ``s\\x.dat`` is ``parts/s/x.dat`` and ``48\\x.dat`` is
``p/48/x.dat``).  Every file that cannot be resolved is reported by name (``missing``);
nothing is ever drawn in its place.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import cache as _cache
from . import connections as _conn
from . import mesh as _mesh
from .colours import is_direct, parse_ldconfig, resolve as _resolve_colour
from .parse import norm_name, parse_file, split_mpd

ROOTS = ("p", "parts", "models")
_REPO = Path(__file__).resolve().parents[2]
SYSTEM_DIR = Path("/usr/share/ldraw")      # Debian's ldraw-parts


class LDrawMissing(Exception):
    """No LDraw part library could be found (the message says how to get one)."""


def find_library(repo=_REPO):
    """The LDraw library folder: ``$LDRAWDIR`` (if it holds LDConfig.ldr), else
    ``<repo>/.venv/share/ldraw``, else :data:`SYSTEM_DIR`.  Raises :class:`LDrawMissing`."""
    cands = []
    env = os.environ.get("LDRAWDIR")
    if env:
        cands.append(Path(env))
    cands += [Path(repo) / ".venv" / "share" / "ldraw", SYSTEM_DIR]
    for c in cands:
        if (c / "LDConfig.ldr").is_file():
            return c
    raise LDrawMissing("no LDraw part library: run `make deps` (installs Debian's ldraw-parts into .venv/share/ldraw)"
                       " or set LDRAWDIR to an LDraw library folder")


def _read_text(path):
    """A file's text: UTF-8 (a byte-order mark dropped), undecodable bytes replaced."""
    return Path(path).read_bytes().decode("utf-8-sig", errors="replace")


@dataclass
class Part:
    """A part flattened in its own frame (LDU; LDraw's frame: -y is up).

    ``triangles`` (N,3,3) float32; ``colours`` (N,) int32 codes (16 = the placement's colour,
    24 or :data:`.colours.EDGE_OF` ``| c`` = an edge colour); ``normals`` (N,3) float32 unit,
    outward where ``certified``; ``edges`` (M,2,3) float32 with ``edge_colours``;
    ``bbox`` (2,3) float64 min/max; ``connections``: list of :class:`.connections.Connection`;
    ``missing``: names of referenced files not found (empty for a complete part).
    """
    name: str
    title: str
    triangles: np.ndarray
    colours: np.ndarray
    normals: np.ndarray
    certified: np.ndarray
    edges: np.ndarray
    edge_colours: np.ndarray
    bbox: np.ndarray
    connections: list
    missing: frozenset = frozenset()


@dataclass
class Placement:
    """One part in a model: library ``part`` name, LDraw ``colour`` code, ``matrix`` (4x4,
    part frame -> model frame, LDU) and the 0-based build ``step`` it is added in."""
    part: str
    colour: int
    matrix: np.ndarray
    step: int = 0


@dataclass
class Model:
    """A model read from an .ldr/.mpd: its parts placed in the main model's frame.

    ``steps``: number of build steps of the main model; ``missing``: unresolved names;
    ``unknown_colours``: placement colour codes neither in LDConfig.ldr nor direct colours.
    A sub-model's parts take the step of the line that places the sub-model.
    """
    placements: list
    steps: int
    missing: set = field(default_factory=set)
    bad_lines: int = 0
    unknown_colours: set = field(default_factory=set)


class Library:
    """An LDraw library folder (``root``; default :func:`find_library`) with in-memory caches
    and, unless ``disk_cache`` is False, flattened parts cached on disk (:mod:`.cache`)."""

    def __init__(self, root=None, disk_cache=True):
        self.root = Path(root) if root is not None else find_library()
        if not (self.root / "LDConfig.ldr").is_file():
            raise LDrawMissing(f"{self.root} is not an LDraw library (no LDConfig.ldr): set LDRAWDIR or run `make deps`")
        self.colours = parse_ldconfig(_read_text(self.root / "LDConfig.ldr"))
        self._index = None
        self._geom = {}            # resolved key -> Geometry
        self._parsed = {}          # resolved key -> LDrawFile
        self._parts = {}
        self.unknown_colours = set()
        self._disk = _cache.folder() if disk_cache else None

    # ---- names -------------------------------------------------------------------------------
    def _build_index(self):
        idx = {r: {} for r in ROOTS}
        for r in ROOTS:
            base = self.root / r
            if not base.is_dir():
                # the folder itself may be named in another case
                hits = [p for p in self.root.iterdir() if p.name.lower() == r and p.is_dir()]
                if not hits:
                    continue
                base = hits[0]
            n = len(str(base)) + 1
            for dirpath, _dirs, files in os.walk(base):
                for fn in files:
                    full = os.path.join(dirpath, fn)
                    idx[r][full[n:].replace(os.sep, "/").lower()] = full
        self._index = idx

    def find(self, name):
        """Path of library file ``name`` (any case, ``\\`` or ``/``) under p/, parts/, models/; None if absent."""
        key = norm_name(name)
        if ".." in key.split("/") or key.startswith("/"):
            return None                  # names stay inside the library
        if self._index is None:          # the usual all-lower-case library: no index needed
            for r in ROOTS:
                p = os.path.join(self.root, r, key)
                if os.path.isfile(p):
                    return p
            self._build_index()
        for r in ROOTS:
            hit = self._index[r].get(key)
            if hit:
                return hit
        return None

    def root_of(self, path):
        """'p', 'parts' or 'models': which library folder holds ``path`` (None if none)."""
        rel = os.path.relpath(path, self.root).replace(os.sep, "/").lower()
        top = rel.split("/", 1)[0]
        return top if top in ROOTS else None

    # ---- geometry ----------------------------------------------------------------------------
    def _parse_path(self, path):
        f = self._parsed.get(path)
        if f is None:
            f = parse_file(_read_text(path), os.path.basename(path))
            self._parsed[path] = f
        return f

    def _geometry(self, path):
        """Flattened geometry of library file ``path`` (memoised)."""
        g = self._geom.get(path)
        if g is None:
            self._geom[path] = _mesh.empty()      # a file referencing itself draws nothing more
            f = self._parse_path(path)
            g = _mesh.flatten(f, self._lib_loader)
            self._geom[path] = g
        return g

    def _lib_loader(self, name):
        p = self.find(name)
        return None if p is None else self._geometry(p)

    def part(self, name):
        """The cached :class:`Part` of library file ``name`` (e.g. '32524.dat' or '32524'); KeyError if absent."""
        key = norm_name(name)
        if not key.endswith((".dat", ".ldr")):
            key += ".dat"
        hit = self._parts.get(key)
        if hit is not None:
            return hit
        path = self.find(key)
        if path is None:
            raise KeyError(f"LDraw file not found in {self.root}: {name}")
        file = self._disk / _cache.key(self.root, key, path) if self._disk is not None else None
        p = _cache.load(file, Part, _conn.Connection) if file is not None and file.is_file() else None
        if p is None:
            p = self._make_part(key, self._parse_path(path).title, self._geometry(path))
            if file is not None:
                try:
                    _cache.save(file, p)
                except OSError:
                    self._disk = None          # read-only home: go on without the disk cache
        self._parts[key] = p
        return p

    def _make_part(self, key, title, g):
        tris = g.tris.astype(np.float32)
        pts = np.concatenate([g.tris.reshape(-1, 3), g.lines.reshape(-1, 3)])
        bbox = np.array([pts.min(0), pts.max(0)]) if len(pts) else np.zeros((2, 3))
        return Part(key, title, tris, g.colour.astype(np.int32), _mesh.normals(g.tris).astype(np.float32),
                    g.cert.copy(), g.lines.astype(np.float32), g.line_colour.astype(np.int32), bbox,
                    _conn.merge(g.conns), g.missing)

    def rgb(self, code, placement_colour=16):
        """RGB (0..1) of mesh colour ``code`` in a placement of colour ``placement_colour``."""
        return _resolve_colour(code, placement_colour, self.colours, self.unknown_colours)

    def colour_known(self, code):
        """True when ``code`` is in LDConfig.ldr or is a direct colour."""
        return code in self.colours or is_direct(code)

    # ---- models ------------------------------------------------------------------------------
    def read_model(self, path=None, text=None, name="model.ldr"):
        """Read an .ldr/.mpd (``path``, or ``text``) -> :class:`Model` of its parts in the main model's frame."""
        if text is None:
            text = _read_text(path)
            name = os.path.basename(path)
        text = text.lstrip("\ufeff")
        folder = Path(path).parent if path is not None else None
        files = split_mpd(text)
        subs = {}
        for i, (fname, ftext) in enumerate(files):
            subs.setdefault(norm_name(fname) if fname else f"<main{i}>", parse_file(ftext, fname or name))
        main = parse_file(files[0][1], files[0][0] or name) if files else parse_file("", name)
        model = Model([], main.steps)
        model.bad_lines = sum(f.bad_lines for f in subs.values())
        top = {norm_name(files[0][0])} if files and files[0][0] else set()
        self._expand(main, np.eye(4), 16, None, subs, folder, model, top)
        model.unknown_colours = {p.colour for p in model.placements if p.colour != 16 and not self.colour_known(p.colour)}
        return model

    def connections(self, placement):
        """The connection points of a placement ``(part, colour, matrix)`` or :class:`Placement`
        in the frame its matrix puts them in (LDU)."""
        if isinstance(placement, Placement):
            name, M = placement.part, placement.matrix
        else:
            name, M = placement[0], placement[2]
        return [c.moved(M) for c in self.part(name).connections]

    def _local_file(self, name, folder):
        if folder is None:
            return None
        key = norm_name(name)
        p = folder / key
        if p.is_file():
            return str(p)
        lower = {q.name.lower(): q for q in folder.iterdir()} if folder.is_dir() else {}
        q = lower.get(key)
        return str(q) if q is not None and q.is_file() else None

    def _expand(self, f, M, colour, step, subs, folder, model, stack):
        for r in f.refs:
            key = norm_name(r.name)
            T = M @ r.matrix
            c = colour if r.colour == 16 else r.colour
            st = r.step if step is None else step
            sub = subs.get(key)
            if sub is not None and sub.part_type not in ("part", "unofficial_part", "shortcut", "unofficial_shortcut"):
                if key in stack:
                    continue
                self._expand(sub, T, c, st, subs, folder, model, stack | {key})
                continue
            if sub is not None:
                geom = _mesh.flatten(sub, lambda n: self._doc_loader(n, subs, folder))
                self._parts.setdefault(key, self._make_part(key, sub.title, geom))
                model.missing |= set(geom.missing)
                model.placements.append(Placement(key, c, T, st))
                continue
            local = self._local_file(r.name, folder)
            if local is not None and self.root_of(local) is None:
                lf = self._parse_path(local)
                if lf.part_type in ("part", "unofficial_part") or lf.tris:
                    self._parts.setdefault(key, self._make_part(key, lf.title, self._geometry(local)))
                    model.placements.append(Placement(key, c, T, st))
                elif key not in stack:
                    self._expand(lf, T, c, st, subs, Path(local).parent, model, stack | {key})
                continue
            path = self.find(key)
            if path is None:
                model.missing.add(r.name)
                continue
            if self.root_of(path) == "models":
                if key not in stack:
                    self._expand(self._parse_path(path), T, c, st, subs, folder, model, stack | {key})
                continue
            part = self.part(key)
            model.missing |= set(part.missing)
            model.placements.append(Placement(part.name, c, T, st))

    def _doc_loader(self, name, subs, folder):
        key = norm_name(name)
        sub = subs.get(key)
        if sub is not None:
            return _mesh.flatten(sub, lambda n: self._doc_loader(n, subs, folder))
        return self._lib_loader(name)
