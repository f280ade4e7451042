"""Read a tag layout (``waldo-tag-layout`` v1): which tags sit where on which brick."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from waldo.mapping.jsonfile import check_header

FORMAT = "waldo-tag-layout"
VERSION = 1


class LayoutError(ValueError):
    """A malformed layout file; the message is meant for the user."""


@dataclass(frozen=True)
class TagLayout:
    """A tag on a brick: black-square edge ``size`` (m), ``T_brick_tag`` 4x4, ``corners`` 4x3 (brick frame)."""
    id: int
    size: float
    T_brick_tag: np.ndarray
    corners: np.ndarray


@dataclass(frozen=True)
class BrickLayout:
    """A brick: its tags and its mesh (vertices Nx3 m, faces Mx3) in the brick frame."""
    id: str
    type: str
    tags: tuple
    vertices: np.ndarray
    faces: np.ndarray


def layout_from_dict(doc) -> dict:
    """{brick id: :class:`BrickLayout`} from a parsed layout document."""
    check_header(doc, FORMAT, VERSION, "tag layout", LayoutError)
    out, seen = {}, set()
    try:
        for b in doc["bricks"]:
            tags = []
            for t in b["tags"]:
                tid = int(t["id"])
                if tid in seen:
                    raise LayoutError(f"tag {tid} appears twice in the layout")
                seen.add(tid)
                T = np.asarray(t["T_brick_tag"], float).reshape(4, 4)
                C = np.asarray(t["corners"], float).reshape(4, 3)
                tags.append(TagLayout(tid, float(t["size"]), T, C))
            V = np.asarray(b["mesh"]["vertices"], float).reshape(-1, 3)
            F = np.asarray(b["mesh"]["faces"], np.int32).reshape(-1, 3)
            out[str(b["id"])] = BrickLayout(str(b["id"]), str(b["type"]), tuple(tags), V, F)
    except (KeyError, TypeError, ValueError) as e:
        if isinstance(e, LayoutError):
            raise
        raise LayoutError(f"malformed tag layout ({e.__class__.__name__}: {e})") from None
    return out


def load_layout(path) -> dict:
    """Read a layout JSON file; errors are :class:`LayoutError`."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise LayoutError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise LayoutError(f"{path}: cannot read a JSON layout ({e})") from None
    return layout_from_dict(doc)
