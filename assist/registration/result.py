"""What registration returns, and the ``waldo-registration`` v1 document (docs/registration.md)."""
from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from .geometry import Similarity

FORMAT = "waldo-registration"
VERSION = 1


@dataclass(frozen=True)
class Problem:
    """One reason to refuse: ``kind`` is unseen, reading, model, rest, swing, pivot, bone or fit."""
    kind: str
    message: str
    brick: str | None = None
    element: str | None = None
    bone: str | None = None
    value: float | None = None


class RegistrationRefused(Exception):
    """Registration cannot be trusted; ``problems`` say why and what to do."""

    def __init__(self, problems, registration=None):
        self.problems = list(problems)
        self.registration = registration
        super().__init__("; ".join(p.message for p in self.problems))


@dataclass(frozen=True)
class JointMeasure:
    """A brick against its parent: twist about the joint axis, the rest (swing), pivot offset."""
    brick: str
    parent: str
    element: str | None
    angle_deg: float            # measured rotation from rest about the joint axis
    swing_deg: float            # rotation not about the axis
    pivot_mm: float             # pivot point displacement against the mount
    axis_error_deg: float | None = None   # joint axis vs the bone axis it drives (at rest)

    def with_axis_error(self, err):
        return replace(self, axis_error_deg=float(err))


@dataclass(frozen=True)
class BoneResidual:
    """How far a bone's part of the prop is from the rest pose."""
    bone: str
    rest_deg: float             # rotation its elements' measured angles give the bone
    position_mm: float | None   # worst measured bone point against the rest pose (prop scale); None: no points
    elements: tuple = ()
    bricks: tuple = ()


@dataclass
class Registration:
    offsets: dict
    joints: dict
    problems: list
    warnings: list
    readings: dict
    configuration: str | None = None
    camera_to_character: Similarity | None = None
    prop_to_character: Similarity | None = None
    T_cam_prop: np.ndarray | None = None
    bones: dict = field(default_factory=dict)
    fit_rms_mm: float | None = None
    fit_max_mm: float | None = None
    points: int = 0

    @property
    def ok(self) -> bool:
        return not self.problems

    def require_ok(self) -> "Registration":
        """Return self, or raise :class:`RegistrationRefused` listing the problems."""
        if self.problems:
            raise RegistrationRefused(self.problems, self)
        return self


def _r(x, n=6):
    return None if x is None else round(float(x), n)


def similarity_dict(S: Similarity) -> dict:
    x, y, z, w = Rotation.from_matrix(S.R).as_quat()
    return {"scale": _r(S.scale, 9), "rotation_wxyz": [_r(v, 9) for v in (w, x, y, z)],
            "translation": [_r(v, 9) for v in S.t], "matrix": [[_r(v, 9) for v in row] for row in S.matrix()]}


def similarity_from_dict(d) -> Similarity:
    w, x, y, z = d["rotation_wxyz"]
    return Similarity(Rotation.from_quat([x, y, z, w]).as_matrix(), np.asarray(d["translation"], float),
                      float(d["scale"]))


def registration_to_dict(reg: Registration, sources: dict | None = None) -> dict:
    """The ``waldo-registration`` v1 document of a (successful) registration."""
    doc = {"format": FORMAT, "version": VERSION,
           "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
           "configuration": reg.configuration, "sources": dict(sources or {}),
           "offsets": {k: _r(v) for k, v in reg.offsets.items()},
           "readings": {k: _r(v) for k, v in reg.readings.items()}}
    if reg.camera_to_character is not None:
        doc["camera_to_character"] = similarity_dict(reg.camera_to_character)
        doc["prop_to_character"] = similarity_dict(reg.prop_to_character)
        doc["T_cam_prop"] = [[_r(v, 9) for v in row] for row in reg.T_cam_prop]
    doc["joints"] = {b: {"parent": j.parent, "element": j.element, "angle_deg": _r(j.angle_deg, 4),
                         "swing_deg": _r(j.swing_deg, 4), "pivot_mm": _r(j.pivot_mm, 3),
                         "axis_error_deg": _r(j.axis_error_deg, 3)} for b, j in reg.joints.items()}
    doc["bones"] = {b: {"rest_deg": _r(r.rest_deg, 4), "position_mm": _r(r.position_mm, 3),
                        "elements": list(r.elements), "bricks": list(r.bricks)} for b, r in reg.bones.items()}
    doc["fit"] = {"points": reg.points, "rms_mm": _r(reg.fit_rms_mm, 3), "max_mm": _r(reg.fit_max_mm, 3)}
    doc["warnings"] = list(reg.warnings)
    return doc


def offsets_from_dict(doc) -> dict:
    """The zero offsets (element id -> reading at rest) of a ``waldo-registration`` document.

    Raises :class:`mapping.errors.MappingError` naming what is wrong.
    """
    from waldo.mapping.errors import MappingError
    from waldo.mapping.jsonfile import check_header
    check_header(doc, FORMAT, VERSION, "registration")
    offsets = doc.get("offsets")
    if not isinstance(offsets, dict) or not offsets:
        raise MappingError("a registration needs a non-empty 'offsets' object")
    for k, v in offsets.items():
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not np.isfinite(v):
            raise MappingError(f"offset of {k!r} is {v!r} (use a finite number)")
    return {k: float(v) for k, v in offsets.items()}
