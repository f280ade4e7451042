"""Rest-pose registration, the pure math: brick poses + readings + rest pose -> offsets, transform, residuals.

:func:`register` takes the prop model, the measured brick poses (camera
frame, metres), the current element readings and the character's rest pose,
and returns a :class:`~assist.registration.result.Registration`:

* per joint, the angle actually measured between a brick and its parent about
  the joint axis (twist), what is left over (swing, degrees) and how far the
  brick sits from its mount (pivot, millimetres);
* per element, the zero offset = reading − measured angle (motors, degrees) or
  the reading itself (linear elements, metres: registration defines where the
  character stands), so ``value − offset`` is the angle from rest even when
  the prop is only roughly at rest;
* the similarity camera → character (rotation, translation, uniform scale),
  fitted (Umeyama) between the character's rest bone points and the prop's
  bone points *with the measured joint angles undone*, and from it the
  prop → character transform (prop frame = the root brick at rest);
* per bone, how far the prop is from the rest pose: degrees (the bone
  rotation its elements' angles give) and millimetres (its measured points
  against the rest pose, at the prop's scale).

Every reason to refuse is a :class:`~assist.registration.result.Problem`
naming the brick (and what to do); unseen bricks refuse at once
(:class:`~assist.registration.result.RegistrationRefused`).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from .geometry import (angle_deg, apply, bone_rest_matrix, fit_similarity, invert, mean_pose,
                       rotation_about, swing_twist)
from .model import PropModel, element_kind
from .result import BoneResidual, JointMeasure, Problem, Registration, RegistrationRefused


@dataclass(frozen=True)
class BrickObservation:
    """A brick's measured pose (camera frame) over the registration frames; ``None`` when never seen."""
    T_cam_brick: np.ndarray | None
    frames_seen: int = 1
    frames_total: int = 1
    tags: tuple = ()                    # tag ids on the brick (for messages)
    tag_px: float | None = None         # median black-square edge of its detected tags (pixels)
    tag_size_m: float | None = None     # its largest tag's black-square edge (metres)
    fx_px: float | None = None          # camera focal length (pixels)


@dataclass(frozen=True)
class Thresholds:
    """Refusal limits (degrees, millimetres at the prop's scale, fraction of frames)."""
    max_rest_deg: float = 10.0          # an element's angle from rest
    max_swing_deg: float = 5.0          # a brick turned off its joint axis (or loose mount)
    max_pivot_mm: float = 10.0          # a brick away from its mount
    max_bone_mm: float = 25.0           # a bone's measured points away from the rest pose
    max_fit_mm: float = 10.0            # RMS of the prop-to-character fit after undoing the joints
    min_seen_fraction: float = 0.5      # a brick must be tracked in at least this share of frames
    warn_axis_deg: float = 10.0         # joint axis vs the bone axis it drives


def _tag_text(tags):
    if not tags:
        return "it has no tag in the layout"
    return ("tag " if len(tags) == 1 else "tags ") + ", ".join(str(t) for t in tags)


def _distance(observations) -> float | None:
    """Median camera distance (m) of the bricks that were seen."""
    z = [float(np.linalg.norm(o.T_cam_brick[:3, 3])) for o in observations.values() if o.T_cam_brick is not None]
    return float(np.median(z)) if z else None


def size_limit(ob: BrickObservation | None, distance_m: float | None) -> str | None:
    """What to do when a brick's tags are too small in the image to be found or to fix its rotation.

    Returns None when the tags are big enough (at least
    :data:`capture.tags.size.MIN_TAG_PX` pixels) or nothing is known about them;
    otherwise a clause naming their size in pixels, the size needed, how close
    the camera must come and how big the tags must be printed for this distance.
    """
    from waldo.capture.tags.size import MIN_TAG_PX, max_distance_for_tag, tag_px, tag_size_for_distance
    if ob is None or ob.tag_size_m is None or ob.fx_px is None or not distance_m:
        return None
    px = ob.tag_px if ob.tag_px is not None else tag_px(ob.tag_size_m, distance_m, ob.fx_px)
    if px >= MIN_TAG_PX:
        return None
    near = max_distance_for_tag(ob.tag_size_m, ob.fx_px)
    big = tag_size_for_distance(distance_m, ob.fx_px)
    return (f"its tags are only {px:.0f} px across at {distance_m:.1f} m, under the {MIN_TAG_PX:.0f} px that "
            f"finding them and a reliable rotation need: move the camera within {near:.2f} m, or print tags of "
            f"{1000 * big:.0f} mm (black square) for {distance_m:.1f} m")


def check_visibility(model: PropModel, observations: dict, th: Thresholds) -> list:
    """Problems for every brick of the model that is not (often enough) seen."""
    out = []
    dist = _distance(observations)
    for bid in model.bricks:
        ob = observations.get(bid)
        seen = 0 if ob is None or ob.T_cam_brick is None else ob.frames_seen
        total = 1 if ob is None else max(ob.frames_total, 1)
        tags = () if ob is None else ob.tags
        small = size_limit(ob, dist)
        if seen == 0:
            todo = small or "turn it so that a tag faces the camera, or clear what hides it"
            out.append(Problem("unseen", f"brick {bid} is not seen ({_tag_text(tags)}): {todo}", brick=bid))
        elif seen < th.min_seen_fraction * total:
            todo = small or "turn it so that a tag faces the camera"
            out.append(Problem("unseen", f"brick {bid} is seen in only {seen} of {total} frames "
                                         f"({_tag_text(tags)}): {todo}", brick=bid))
    return out


def _joint_transform(b, angle):
    """T_parent_brick of brick model ``b`` with its joint at ``angle`` (degrees)."""
    if b.joint is None:
        return b.T_parent_brick
    return b.T_parent_brick @ rotation_about(b.joint.axis, b.joint.pivot, angle)


def _root_to_brick(model, bid, angles):
    """T_root_brick along the chain with the given joint angles (dict brick -> degrees)."""
    T = np.eye(4)
    for cid in model.chain(bid)[1:]:
        T = T @ _joint_transform(model.bricks[cid], angles.get(cid, 0.0))
    return T


def measure_joints(model: PropModel, poses: dict) -> dict:
    """{brick id: :class:`JointMeasure`} for every brick with a parent (twist, swing, pivot offset)."""
    out = {}
    for b in model.bricks.values():
        if b.parent is None:
            continue
        T_rel = invert(poses[b.parent]) @ poses[b.id]                 # measured T_parent_brick
        R_delta = b.T_parent_brick[:3, :3].T @ T_rel[:3, :3]          # rest -> measured, brick frame
        if b.joint is not None:
            twist, swing = swing_twist(R_delta, b.joint.axis)
            pivot = b.joint.pivot
        else:
            twist, swing, pivot = 0.0, angle_deg(R_delta), np.zeros(3)
        expected = apply(b.T_parent_brick, pivot)                     # the pivot does not move with the joint
        pivot_mm = 1000.0 * float(np.linalg.norm(apply(T_rel, pivot) - expected))
        out[b.id] = JointMeasure(b.id, b.parent, b.element, twist, swing, pivot_mm)
    return out


def _bone_deviation_deg(bone, config, angles_by_element):
    """Angle (degrees) of the bone rotation its rot bindings give from the measured element angles."""
    order = (config.get("rotation_orders") or {}).get(bone, "")
    if not order:
        return 0.0
    theta = [0.0] * len(order)
    for bd in config["bindings"]:
        if bd["bone"] == bone and bd["channel"] == "rot" and bd["element"] in angles_by_element:
            theta[bd["slot"]] += bd.get("sign", 1) * bd.get("scale", 1.0) * angles_by_element[bd["element"]]
    return float(np.degrees(Rotation.from_euler(order.upper(), theta, degrees=True).magnitude()))


def _character_point(arm, bone, role):
    b = arm[bone]
    h, t = np.asarray(b.head, float), np.asarray(b.tail, float)
    if role == "head":
        return h
    if role == "tail":
        return t
    return h + np.linalg.norm(t - h) * bone_rest_matrix(h, t, b.roll)[:, 2]


def register(model: PropModel, observations: dict, readings: dict, armature, config: dict,
             thresholds: Thresholds = Thresholds(), chain=None) -> Registration:
    """Register the prop to the character's rest pose (see the module docstring).

    Parameters
    ----------
    model : PropModel
    observations : dict
        brick id -> :class:`BrickObservation` (camera frame, metres).
    readings : dict
        element id -> current reading (degrees for motors and gyros, metres otherwise).
    armature : mapping.armature.Armature
        The character; bone heads/tails in armature space.
    config : dict
        The rig-map configuration the prop is built for (its ``bindings``, ``rotation_orders``).
    thresholds : Thresholds
    chain : ChainFit, optional
        The kinematic fit of all frames (:func:`~assist.registration.chainfit.fit_chain`).  When
        given, the joint angles and the root poses come from it, and swing / pivot compare each
        brick's own fit (:attr:`ChainFit.T_cam_free`) with its parent's; otherwise everything comes
        from the per-brick poses of ``observations``.

    Raises
    ------
    RegistrationRefused
        At once when a brick of the model is not seen (naming every such brick).
    """
    th = thresholds
    unseen = check_visibility(model, observations, th)
    if unseen:
        raise RegistrationRefused(unseen)
    problems, warnings = [], []
    if chain is None:
        poses = {bid: np.asarray(observations[bid].T_cam_brick, float) for bid in model.bricks}
    else:
        poses = {bid: np.asarray(chain.T_cam_free[bid], float) if chain.T_cam_free.get(bid) is not None
                 else chain.T_cam_root[model.root_of(bid)] @ _root_to_brick(model, bid, chain.angles)
                 for bid in model.bricks}
    bindings = {bd["element"]: bd for bd in config.get("bindings", [])}

    # 1. joints: the angle actually measured between each brick and its parent
    joints = measure_joints(model, poses)
    if chain is not None:
        joints = {bid: replace(j, angle_deg=float(chain.angles.get(bid, 0.0)) if model.bricks[bid].joint else 0.0)
                  for bid, j in joints.items()}
    angles = {bid: j.angle_deg for bid, j in joints.items()}
    dist = _distance(observations)
    for j in joints.values():
        jointed = model.bricks[j.brick].joint is not None
        # tags too small in the image give a loose rotation: say so rather than blame the mount
        small = size_limit(observations.get(j.brick), dist) or size_limit(observations.get(j.parent), dist)
        todo = (f"{small} (or check how it is attached)" if small else "check how it is attached")
        if j.swing_deg > th.max_swing_deg:
            where = f"its joint axis on {j.parent}" if jointed else f"its rest pose on {j.parent}"
            problems.append(Problem("swing", f"brick {j.brick} is turned {j.swing_deg:.1f}° off {where} "
                                             f"(limit {th.max_swing_deg:g}°): {todo}",
                                    brick=j.brick, value=j.swing_deg))
        if j.pivot_mm > th.max_pivot_mm:
            problems.append(Problem("pivot", f"brick {j.brick} sits {j.pivot_mm:.0f} mm away from its mount on "
                                             f"{j.parent} (limit {th.max_pivot_mm:g} mm): {todo}",
                                    brick=j.brick, value=j.pivot_mm))

    # 2. zero offsets
    offsets, angle_of_element = {}, {}
    elements = [bd["element"] for bd in config.get("bindings", [])]
    elements += [b.element for b in model.bricks.values() if b.element and b.element not in elements]
    for el in elements:
        kind = element_kind(el)
        if kind == "command":
            continue
        brick = model.brick_of(el)
        if kind == "rotary" and brick is None:
            bone = bindings[el]["bone"] if el in bindings else "?"
            problems.append(Problem("model", f"element {el} drives {bone} but no brick of the prop model carries "
                                             f"it", element=el))
            continue
        if el not in readings or readings[el] is None:
            problems.append(Problem("reading", f"there is no reading for element {el}", element=el,
                                    brick=None if brick is None else brick.id))
            continue
        if kind == "rotary":
            a = angles[brick.id]
            angle_of_element[el] = a
            offsets[el] = float(readings[el]) - a
            if abs(a) > th.max_rest_deg:
                bone = bindings[el]["bone"] if el in bindings else None
                target = f"{bone}'s rest pose" if bone else "its rest angle"
                problems.append(Problem("rest", f"turn brick {brick.id} by {-a:+.1f}° about its motor axis: it is "
                                                f"{abs(a):.1f}° from {target} (limit {th.max_rest_deg:g}°)",
                                        brick=brick.id, element=el, bone=bone, value=a))
        else:
            offsets[el] = float(readings[el])

    # 3. the prop with its joints undone, fitted to the character's rest pose
    if chain is None:
        root_est = {bid: poses[bid] @ invert(_root_to_brick(model, bid, angles)) for bid in model.bricks}
    else:
        root_est = {bid: chain.T_cam_root[model.root_of(bid)] for bid in model.bricks}
    xs, xs_meas, ys, keys = [], [], [], []
    for b in model.bricks.values():
        T_rest = root_est[b.id] @ _root_to_brick(model, b.id, {})
        for p in b.points:
            if p.bone not in armature:
                problems.append(Problem("model", f"brick {b.id}: bone {p.bone!r} is not in armature "
                                                 f"{armature.name!r}", brick=b.id, bone=p.bone))
                continue
            xs.append(apply(T_rest, p.position))
            xs_meas.append(apply(poses[b.id], p.position))
            ys.append(_character_point(armature, p.bone, p.role))
            keys.append((b.id, p.bone, p.role))
    S_cam = None
    if len(xs) >= 3:
        try:
            S_cam = fit_similarity(np.array(xs), np.array(ys))
        except ValueError:
            pass
    if S_cam is None:
        problems.append(Problem("model", f"the prop model gives {len(xs)} bone point(s), not 3 off one line: add "
                                         f"\"head\"/\"tail\"/\"z\" points to its bricks"))
        return Registration(offsets=offsets, joints=joints, problems=problems, warnings=warnings,
                            readings=dict(readings), configuration=config.get("name"))
    xs, xs_meas, ys = np.array(xs), np.array(xs_meas), np.array(ys)
    fit_err_mm = 1000.0 * np.linalg.norm(S_cam(xs) - ys, axis=1) / S_cam.scale
    fit_rms = float(np.sqrt(np.mean(fit_err_mm ** 2)))
    if fit_rms > th.max_fit_mm:
        problems.append(Problem("fit", f"the prop does not match the character's shape (RMS {fit_rms:.0f} mm at "
                                       f"the prop's scale, limit {th.max_fit_mm:g} mm): check the prop model's bone "
                                       f"points and T_parent_brick"))
    root0 = model.roots[0]
    T_cam_prop = mean_pose([root_est[bid] for bid in model.bricks if model.root_of(bid) == root0])

    # 4. per bone: degrees from the element angles, millimetres from the measured points
    meas_err_mm = 1000.0 * np.linalg.norm(S_cam(xs_meas) - ys, axis=1) / S_cam.scale
    bones = {}
    bone_names = list(dict.fromkeys([bd["bone"] for bd in config.get("bindings", [])] + [k[1] for k in keys]))
    for bone in bone_names:
        idx = [i for i, k in enumerate(keys) if k[1] == bone]
        els = [el for el, bd in bindings.items() if bd["bone"] == bone]
        mm = float(max(meas_err_mm[i] for i in idx)) if idx else None
        deg = _bone_deviation_deg(bone, config, angle_of_element)
        carriers = sorted({keys[i][0] for i in idx})
        bones[bone] = BoneResidual(bone, deg, mm, tuple(els), tuple(carriers))
        if mm is not None and mm > th.max_bone_mm:
            turn = [model.brick_of(e).id for e in els if model.brick_of(e) is not None] or carriers
            problems.append(Problem("bone", f"{bone} is {mm:.0f} mm from its rest position (limit "
                                            f"{th.max_bone_mm:g} mm): turn brick {', '.join(turn)} back to the rest "
                                            f"pose", bone=bone, brick=turn[0] if turn else None, value=mm))

    # 5. warn when a joint axis does not line up with the bone axis it drives
    for el, bd in bindings.items():
        brick = model.brick_of(el)
        if bd["channel"] != "rot" or brick is None or brick.joint is None or bd["bone"] not in armature:
            continue
        T_rest = root_est[brick.id] @ _root_to_brick(model, brick.id, {})
        a_char = S_cam.R @ T_rest[:3, :3] @ brick.joint.axis
        b = armature[bd["bone"]]
        bone_axis = bone_rest_matrix(b.head, b.tail, b.roll)[:, "xyz".index(bd["axis"])] * bd.get("sign", 1)
        err = float(np.degrees(np.arccos(np.clip(a_char @ bone_axis, -1.0, 1.0))))
        joints[brick.id] = joints[brick.id].with_axis_error(err)
        if err > th.warn_axis_deg:
            hint = " (reversed: set the binding's sign to -1)" if err > 180 - th.warn_axis_deg else ""
            warnings.append(f"brick {brick.id}'s joint axis is {err:.0f}° off {bd['bone']}'s {bd['axis']} axis"
                            f"{hint}")

    return Registration(offsets=offsets, joints=joints, camera_to_character=S_cam,
                        prop_to_character=S_cam.compose(T_cam_prop), T_cam_prop=T_cam_prop,
                        bones=bones, fit_rms_mm=fit_rms, fit_max_mm=float(fit_err_mm.max()),
                        problems=problems, warnings=warnings, readings=dict(readings),
                        configuration=config.get("name"), points=len(xs))
