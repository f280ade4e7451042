"""Interface elements: the EV3 catalog, the Kinect hip channels, element lists.

The catalog (``mapping/data/elements.json``) holds each element type's operating
range (metres; ``null`` for unlimited) and annoyance values (0-100, paper
Appendix B / ``original-system.md`` §5).  A user file given to
:func:`load_catalog` is merged over it type by type.

An element list such as ``"3xlarge,1xmedium,1xultrasonic,hip"`` becomes a list
of :class:`Element`; each DOF-providing element offers one :class:`Channel`
(the hip offers three: ``hip.x``, ``hip.y``, ``hip.z``).  Element ids are the
type and a per-type count from 1 (``large1``, ``large2``, ``medium1``).
"""
from __future__ import annotations

import copy
import json
import re
from dataclasses import dataclass
from importlib import resources

from .errors import MappingError
from .jsonfile import load_json_file

_ITEM = re.compile(r"^\s*(?:(\d+)\s*[x×*]\s*)?([A-Za-z][\w\-]*)\s*$")


@dataclass(frozen=True)
class Channel:
    """One scalar an element provides.

    ``axis`` is fixed for body-tracked channels (the hip's x, y, z) and ``None``
    for a brick, which can be mounted on any axis.  ``range_m`` is ``None`` for
    unlimited range.  ``rotational`` is true for motors and gyros, the elements
    that natively provide orientation (paper §4.1.2, P|O counting).
    """
    id: str
    element: str
    type: str
    kind: str
    axis: str | None
    range_m: float | None
    annoyance: dict
    rotational: bool

    def range_cost(self, max_range):
        """Paper eq. (4): 1 - range / max_range, in [0, 1] (0 for unlimited)."""
        if self.range_m is None:
            return 0.0
        return min(1.0, max(0.0, 1.0 - self.range_m / max_range))

    def annoyance_cost(self, dof_kind, axis):
        """Annoyance in [0, 1] of driving a ``dof_kind`` ("rot"/"loc") DOF on ``axis``.

        ``axis`` is ``"L"`` for the generic position slot (P&O, brick elements).
        """
        table = self.annoyance.get(dof_kind, {})
        return table.get(axis, table.get("L", 100)) / 100.0


@dataclass(frozen=True)
class Element:
    id: str
    type: str
    kind: str          # "tui", "nui" or "command"
    label: str


@dataclass(frozen=True)
class ElementSet:
    """The elements at hand for one mapping run."""
    elements: tuple
    channels: tuple
    max_range: float
    notes: tuple = ()

    @property
    def n(self):
        return len(self.channels)

    @property
    def rotational(self):
        return [c for c in self.channels if c.rotational]

    @property
    def commands(self):
        return [e for e in self.elements if e.kind == "command"]

    def channel(self, cid):
        for c in self.channels:
            if c.id == cid:
                return c
        raise KeyError(cid)


def _deep_merge(base, over):
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def default_catalog():
    text = resources.files(__package__).joinpath("data/elements.json").read_text(encoding="utf-8")
    return json.loads(text)


def load_catalog(path=None):
    """The built-in catalog, with a user JSON file (same layout) merged over it."""
    cat = default_catalog()
    if path is None:
        return cat
    user = load_json_file(path)
    if not isinstance(user, dict) or not isinstance(user.get("types", {}), dict):
        raise MappingError(f"element catalog {path}: expected an object with a 'types' object")
    merged = _deep_merge(cat, user)
    try:
        validate_catalog(merged)
    except MappingError as e:
        raise MappingError(f"element catalog {path}: {e}") from None
    return merged


def _is_num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v


def _check_annoyance(ann, where):
    if not isinstance(ann, dict):
        raise MappingError(f"{where}: 'annoyance' must be an object with 'rot' and 'loc'")
    for kind in ("rot", "loc"):
        table = ann.get(kind)
        if not isinstance(table, dict) or not all(_is_num(v) and 0 <= v <= 100 for v in table.values()):
            raise MappingError(f"{where}: annoyance.{kind} must map axes to numbers from 0 to 100")


def _check_range(v, where):
    if v is not None and not (_is_num(v) and v > 0):
        raise MappingError(f"{where}: range_m must be a positive number of metres or null, got {v!r}")


def validate_catalog(cat):
    """Check value types of a (merged) catalog; raises :class:`MappingError`."""
    if not _is_num(cat.get("max_range_m", 4.0)) or cat.get("max_range_m", 4.0) <= 0:
        raise MappingError("max_range_m must be a positive number")
    for name, t in cat.get("types", {}).items():
        where = f"type {name!r}"
        if not isinstance(t, dict) or t.get("kind") not in ("tui", "nui", "command"):
            raise MappingError(f"{where}: needs 'kind' set to 'tui', 'nui' or 'command'")
        if not isinstance(t.get("aliases", []), list):
            raise MappingError(f"{where}: 'aliases' must be a list of names")
        if t["kind"] == "command":
            continue
        if "channels" in t:
            if not isinstance(t["channels"], dict) or not t["channels"]:
                raise MappingError(f"{where}: 'channels' must map axes to channel descriptions")
            for ax, ch in t["channels"].items():
                if not isinstance(ch, dict):
                    raise MappingError(f"{where}: channel {ax!r} must be an object")
                _check_range(ch.get("range_m"), f"{where} channel {ax!r}")
                _check_annoyance(ch.get("annoyance"), f"{where} channel {ax!r}")
        else:
            _check_range(t.get("range_m"), where)
            _check_annoyance(t.get("annoyance"), where)


def _resolve(catalog, word):
    w = word.lower()
    for name, t in catalog["types"].items():
        if w == name or w in t.get("aliases", []):
            return name
    known = ", ".join(sorted(catalog["types"]))
    raise MappingError(f"unknown element {word!r} (known: {known})")


MAX_COUNT = 10_000


def parse_elements(spec, mode="tui+nui", catalog=None, limit=None):
    """Parse an element list for a mapping mode.

    Parameters
    ----------
    spec : str
        Comma-separated items ``[N x]type``, e.g. ``"3xlarge,1xmedium,hip"``.
    mode : {"tui", "nui", "tui+nui"}
        In TUI+NUI the Kinect-tracked hip is added when not listed (paper
        §4.1.1); in TUI a listed hip is an error; NUI uses the Kinect skeleton
        and takes no brick elements.
    limit : int, optional
        The most elements of one type the armature can use (its DOF count):
        larger counts are capped to it, with a note.  Without it, a count
        above :data:`MAX_COUNT` is refused.
    """
    catalog = catalog or default_catalog()
    counts, order = {}, []
    for raw in (spec or "").split(","):
        if not raw.strip():
            continue
        m = _ITEM.match(raw)
        if not m:
            raise MappingError(f"cannot read element {raw.strip()!r}: write items like '3xlarge' or 'hip'")
        digits = m.group(1) or "1"
        t = _resolve(catalog, m.group(2))
        k = int(digits) if len(digits) <= 12 else 10 ** 12
        if k < 1:
            raise MappingError(f"element {raw.strip()!r}: the count must be at least 1")
        if limit is None and k > MAX_COUNT:
            raise MappingError(f"element {raw.strip()!r}: at most {MAX_COUNT} elements of one type")
        if t not in counts:
            order.append(t)
        counts[t] = counts.get(t, 0) + k
    if counts.get("hip", 0) > 1:
        raise MappingError("there is only one hip: list 'hip' once")
    if mode == "nui":
        bricks = [t for t in order if catalog["types"][t]["kind"] == "tui"]
        if bricks:
            raise MappingError("NUI mode maps to the Kinect skeleton only: drop the brick elements or use --mode tui+nui")
    if mode == "tui" and "hip" in counts:
        raise MappingError("the hip is a body-tracked element: use --mode tui+nui to map it")
    if mode == "tui+nui" and "hip" not in counts:
        order.append("hip")
        counts["hip"] = 1
    notes = []
    if limit is not None:
        cap = max(1, int(limit))
        for t in order:
            if counts[t] > cap and t != "hip":
                notes.append(f"{counts[t] if counts[t] < 10 ** 12 else 'so many'} {t} elements given, "
                             f"but the armature has {cap} DOFs: {cap} used")
                counts[t] = cap
    elements, channels = [], []
    for t in order:
        info = catalog["types"][t]
        for i in range(1, counts[t] + 1):
            if t == "hip":
                eid = "hip"
                elements.append(Element(eid, t, info["kind"], info.get("label", t)))
                for ax, ch in info["channels"].items():
                    channels.append(Channel(f"hip.{ax}", eid, t, info["kind"], ax,
                                            ch.get("range_m"), ch["annoyance"], False))
                continue
            eid = f"{t}{i}"
            elements.append(Element(eid, t, info["kind"], info.get("label", t)))
            if info["kind"] == "command":
                continue
            channels.append(Channel(eid, eid, t, info["kind"], None, info.get("range_m"),
                                    info["annoyance"], info.get("family") == "motor" or t == "gyro"))
    if mode != "nui" and not channels:
        raise MappingError("no element that controls a DOF was given (touch sensors only trigger commands)")
    return ElementSet(tuple(elements), tuple(channels), float(catalog.get("max_range_m", 4.0)), tuple(notes))
