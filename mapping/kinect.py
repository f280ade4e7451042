"""The Kinect v1 skeleton as the NUI source armature (paper §4.1.4, Table 5).

Data: ``mapping/data/kinect_v1.json`` (20 joints, five chains whose levels
restart at their first joint, rotation axes with their ranges in degrees, the
position range per axis and chain).  :meth:`KinectSource.cra` is the component
range + annoyance of driving a target bone with one joint
(``original-system.md`` §5, ``ComponentRangeAnnoyanceScore2``).
"""
from __future__ import annotations

import json
from importlib import resources

import numpy as np
from .lsap import linear_sum_assignment

from .elements import default_catalog
from .similarity import adjacency
from .symmetry import side


class KinectSource:
    """The Kinect v1 skeleton as the NUI source armature (``data/kinect_v1.json``)."""

    _instance = None

    def __init__(self, data, max_range=4.0):
        self.data = data
        js = data["joints"]
        self.names = [j["name"] for j in js]
        idx = {n: i for i, n in enumerate(self.names)}
        self.adj = adjacency([idx.get(j["parent"]) for j in js], len(js))
        self.level = {j["name"]: j["level"] for j in js}
        self.side = {j["name"]: side(j["name"]) for j in js}
        self.rot = {j["name"]: j["rot"] for j in js}
        self.chain = {j["name"]: j["chain"] for j in js}
        self.loc_range = data["loc_range_m"]
        self.max_range = max_range
        self.capacity = data["capacity_dofs"]
        self.annoy = default_catalog()["types"]["hip"]["channels"]

    @classmethod
    def load(cls):
        if cls._instance is None:
            text = resources.files(__package__).joinpath("data/kinect_v1.json").read_text(encoding="utf-8")
            cls._instance = cls(json.loads(text))
        return cls._instance

    def rot_axes(self, joint):
        return tuple(a for a in ("x", "y", "z") if a in self.rot[joint])

    def _loc_range_cost(self, joint, h):
        r = self.loc_range[h]
        if isinstance(r, dict):
            r = r[self.chain[joint]]
        return max(0.0, 1.0 - r / self.max_range)

    def cra(self, joint, rot, loc, w):
        """Component range and annoyance of driving (rot, loc) with a joint.

        Returns (weighted range, weighted annoyance, bindings) or ``None`` when
        the joint cannot drive the bone (``original-system.md`` §5 CRA: every
        rotation axis must exist on the joint; positions go to the joint's
        x, y, z channels by a Hungarian assignment).
        """
        axes = self.rot_axes(joint)
        nd = len(rot) + len(loc)
        if nd == 0 or nd > len(axes) + 3 or any(a not in axes for a in rot):
            return None
        rng = ann = 0.0
        binds = []
        for a in rot:
            rc = 1.0 - self.rot[joint][a] / 360.0
            ac = self.annoy[a]["annoyance"]["rot"][a] / 100.0
            rng += w["range"] * rc / nd
            ann += w["annoyance"] * ac / nd
            binds.append(("rot", a, f"kinect.{joint}.rot.{a}", (w["range"] * rc + w["annoyance"] * ac) / nd))
        if loc:
            hs = ("x", "y", "z")
            c = np.array([[(w["range"] * self._loc_range_cost(joint, h)
                            + w["annoyance"] * self.annoy[h]["annoyance"]["loc"][a] / 100.0) / nd for h in hs]
                          for a in loc])
            r_, c_ = linear_sum_assignment(c)
            for i, j in zip(r_, c_):
                h = hs[j]
                rng += w["range"] * self._loc_range_cost(joint, h) / nd
                ann += w["annoyance"] * self.annoy[h]["annoyance"]["loc"][loc[i]] / 100.0 / nd
                binds.append(("loc", loc[i], f"kinect.{joint}.loc.{h}", float(c[i, j])))
        return rng, ann, binds
