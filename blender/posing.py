"""Posing an armature from element values through a rig-map configuration.

Semantics (the ``waldo-rigmap`` format, docs/formats.md):

* an element's relative value is ``v - offset`` (offset = the reading captured by
  :meth:`Poser.register`, 0 until then);
* a rot binding gives ``θ = sign·scale·(v - offset)`` degrees to slot ``slot`` of
  the bone's rotation order ``o``; the bone's pose rotation in its local space,
  relative to rest, is ``R = R_o0(θ0)·R_o1(θ1)·R_o2(θ2)`` (column vectors,
  right-handed: a positive angle turns the way the element turns; unbound
  slots are 0);
* a loc binding sets ``location[axis] = sign·scale·(v - offset)`` metres in bone space;
* ``R`` is written in the pose bone's own rotation mode: quaternion (kept in the
  hemisphere of the previous value), any of the six Euler orders (the Euler
  triple nearest the previous one, so keys interpolate smoothly) or axis-angle.
  Where the order is the bone's own Euler mode in the rig map's convention (the
  mode reversed: Blender's ``XYZ`` is ``Rz·Ry·Rx`` = order ``"zyx"``; or a
  subsequence of it), the slot angles are written straight into the matching
  ``rotation_euler`` channels, so each element maps 1:1 onto one F-curve (no
  wrap to ±180°, no re-solve of the Euler triple).

IK: a bone owning a *targetless* IK constraint is an end-effector.  Blender
ignores the pose location of such a (usually connected) bone, so its location
bindings drive a goal: an Empty named ``<object>.<bone>.goal``, parented to the
armature object and set as the constraint's target (remembered in the pose
bone's ``"waldo_ik_goal"`` property).  The goal sits at the bone's rest tail (head
if ``use_tail`` is off) moved by ``location`` along the bone's rest axes, in the
frame of the bone above the IK chain, so the chain reaches where a plain bone
would have gone.  Bones targeted by an IK constraint are ordinary loc bones.
"""
from __future__ import annotations

import math

import bpy
from mathutils import Matrix, Quaternion, Vector

from waldo.mapping.errors import MappingError

GOAL_PROP = "waldo_ik_goal"
_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


def rotation_matrix(order, angles_deg):
    """``R_o0(θ0)·R_o1(θ1)·…`` as a 3×3 ``mathutils.Matrix`` (angles in degrees)."""
    m = Matrix.Identity(3)
    for axis, ang in zip(order, angles_deg):
        if ang:
            m = m @ Matrix.Rotation(math.radians(ang), 3, axis.upper())
    return m


_EULER_MODES = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def euler_channels(mode, order):
    """Channel index (0 x, 1 y, 2 z) of each slot of ``order`` when it writes
    1:1 into a bone of Euler ``mode``, else None.

    Blender's mode ``"YXZ"`` applies y first, then x, then z: ``R = Rz·Rx·Ry``,
    the rig-map order ``"zxy"``.  Any order whose slots appear in that sequence
    (distinct axes, same relative order) composes to the same matrix as the
    Euler triple with its unbound channels 0.
    """
    if mode not in _EULER_MODES or len(set(order)) != len(order):
        return None
    seq = mode.lower()[::-1]
    pos = [seq.index(a) for a in order]
    if pos != sorted(pos):
        return None
    return tuple(_AXIS_INDEX[a] for a in order)


def set_rotation(pb, rot):
    """Write the 3×3 rotation ``rot`` (bone local space) in ``pb``'s rotation mode."""
    mode = pb.rotation_mode
    if mode == "QUATERNION":
        q = rot.to_quaternion()
        q.make_compatible(pb.rotation_quaternion)
        pb.rotation_quaternion = q
    elif mode == "AXIS_ANGLE":
        axis, angle = rot.to_quaternion().to_axis_angle()
        pb.rotation_axis_angle = (angle, axis.x, axis.y, axis.z)
    else:
        pb.rotation_euler = rot.to_euler(mode, pb.rotation_euler)


def set_rotation_quaternion(pb, q):
    """Write the unit quaternion ``q`` (bone local space) in ``pb``'s rotation mode."""
    mode = pb.rotation_mode
    if mode == "QUATERNION":
        q.make_compatible(pb.rotation_quaternion)
        pb.rotation_quaternion = q
    elif mode == "AXIS_ANGLE":
        axis, angle = q.to_axis_angle()
        pb.rotation_axis_angle = (angle, axis.x, axis.y, axis.z)
    else:
        pb.rotation_euler = q.to_euler(mode, pb.rotation_euler)


def get_rotation(pb):
    """The pose bone's rotation as a 3×3 matrix, whatever its rotation mode."""
    mode = pb.rotation_mode
    if mode == "QUATERNION":
        return pb.rotation_quaternion.normalized().to_matrix()
    if mode == "AXIS_ANGLE":
        angle, x, y, z = pb.rotation_axis_angle
        return Quaternion(Vector((x, y, z)), angle).to_matrix()
    return pb.rotation_euler.to_matrix()


def targetless_ik(pb):
    """The active targetless (or Waldo-goal) IK constraint owned by ``pb``, or None."""
    for c in pb.constraints:
        if c.type == "IK" and not c.mute and c.influence > 0:
            goal = pb.get(GOAL_PROP)
            if c.target is None or (goal and c.target.name == goal):
                return c
    return None


def ensure_goal(obj, pb, con):
    """The Empty that stands for ``pb``'s targetless IK goal (created on first use)."""
    name = pb.get(GOAL_PROP)
    goal = bpy.data.objects.get(name) if name else None
    if goal is None:
        goal = bpy.data.objects.new(f"{obj.name}.{pb.name}.goal", None)
        goal.empty_display_type = "SPHERE"
        goal.empty_display_size = max(0.01, 0.2 * pb.bone.length)
        for coll in obj.users_collection or (bpy.context.scene.collection,):
            coll.objects.link(goal)
        goal.parent = obj
        goal.matrix_parent_inverse = Matrix.Identity(4)
        pb[GOAL_PROP] = goal.name
    if con.target is not goal:
        con.target = goal
        con.subtarget = ""
    return goal


def _above_chain(pb, con):
    """The pose bone just above ``con``'s IK chain, or None."""
    cur = pb if con.use_tail else pb.parent
    n = con.chain_count
    k = 0
    while cur is not None and (n == 0 or k < n):
        cur, k = cur.parent, k + 1
    return cur


def goal_position(obj, pb, con, loc):
    """Armature-space goal for an effector moved by ``loc`` (bone space, metres)."""
    bone = pb.bone
    base = bone.tail_local if con.use_tail else bone.head_local
    p = base + bone.matrix_local.to_3x3() @ Vector(loc)
    above = _above_chain(pb, con)
    if above is not None:
        p = above.matrix @ above.bone.matrix_local.inverted() @ p
    return p


class Poser:
    """Applies element values to an armature object through a rig map.

    Parameters
    ----------
    obj : bpy.types.Object
        The armature object.
    rigmap : blender.rigmap.RigMap
        The parsed rig map (see :func:`blender.rigmap.load_rigmap`).
    configuration : str, optional
        Name of the active configuration (default: the first).
    """

    def __init__(self, obj, rigmap, configuration=None):
        if obj is None or obj.type != "ARMATURE":
            raise MappingError(f"{getattr(obj, 'name', obj)!r} is not an armature object")
        missing = sorted({b.bone for c in rigmap.configurations for b in c.bindings} - set(obj.pose.bones.keys()))
        if missing:
            raise MappingError(f"armature {obj.name!r} has no bone {missing[0]!r} used by the rig map")
        self.obj = obj
        self.rigmap = rigmap
        self.offsets = {}
        self.values = {}
        self.config = rigmap.configuration(configuration) if configuration else rigmap.configurations[0]
        self._plan()

    # ------------------------------------------------------------ configuration
    def set_configuration(self, name):
        """Switch the active configuration (bones of the old one keep their pose)."""
        self.config = self.rigmap.configuration(name)
        self._plan()

    def _plan(self):
        """Pre-resolve the active configuration's bindings per bone (for speed)."""
        pbs = self.obj.pose.bones
        rot, loc, eff = {}, {}, {}
        for b in self.config.bindings:
            pb = pbs[b.bone]
            if b.channel == "rot":
                order = self.config.rotation_orders[b.bone]
                rot.setdefault(b.bone, (pb, order, pb.rotation_mode, euler_channels(pb.rotation_mode, order),
                                        []))[4].append(b)
            else:
                con = targetless_ik(pb)
                target = eff if con is not None else loc
                target.setdefault(b.bone, (pb, con, []))[2].append(b)
        self._rot, self._loc, self._eff = rot, loc, eff

    @property
    def bones(self):
        """Bones the active configuration drives (its ``bones`` list)."""
        return self.config.bones

    # ------------------------------------------------------------ registration
    def register(self, values):
        """Take ``values`` (element id → reading) as the rest pose: they become the offsets."""
        self.offsets.update({k: float(v) for k, v in values.items()})
        self.values.update(self.offsets)

    def _rel(self, b):
        return b.sign * b.scale * (self.values.get(b.element, self.offsets.get(b.element, 0.0))
                                   - self.offsets.get(b.element, 0.0))

    # ------------------------------------------------------------ posing
    def apply(self, values):
        """Pose the active configuration's bones from ``values`` (element id → reading).

        Elements missing from ``values`` keep their last reading.  Returns the
        names of the bones (and IK effectors) that were set.
        """
        for k, v in values.items():
            if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
                self.values[k] = float(v)
        done = []
        for name, (pb, order, mode, direct, binds) in self._rot.items():
            angles = [0.0] * len(order)
            for b in binds:
                angles[b.slot] += self._rel(b)
            if direct is not None and pb.rotation_mode == mode:     # (the mode may change after planning)
                e = [0.0, 0.0, 0.0]
                for ch, ang in zip(direct, angles):
                    e[ch] = math.radians(ang)
                pb.rotation_euler = e
            else:
                set_rotation(pb, rotation_matrix(order, angles))
            done.append(name)
        for name, (pb, _con, binds) in self._loc.items():
            for b in binds:
                pb.location[_AXIS_INDEX[b.axis]] = self._rel(b)
            done.append(name)
        if self._eff:
            bpy.context.view_layer.update()     # the frame above each chain must be current
            for name, (pb, con, binds) in self._eff.items():
                loc = [0.0, 0.0, 0.0]
                for b in binds:
                    loc[_AXIS_INDEX[b.axis]] = self._rel(b)
                goal = ensure_goal(self.obj, pb, con)
                goal.location = goal_position(self.obj, pb, con, loc)
                done.append(name)
        return done

    def rest(self):
        """Pose the active configuration's bones as at registration (all relative values 0)."""
        return self.apply(dict(self.offsets))
