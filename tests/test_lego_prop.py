"""The prop in real LEGO parts: a kinematic proof against the character's forward kinematics, pins and
axles in the holes the LDraw library itself says the parts have, every part in the library, and LeoCAD
(an independent LDraw reader) placing every part where Waldo does."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from waldo.assist.assembly.errors import AssemblyError
from waldo.assist.assembly.lego import design_prop, to_ldraw
from waldo.assist.assembly.lego.design import BONE_TO_PROP
from waldo.assist.assembly.lego.mpd import write_mpd

ROOT = os.path.join(os.path.dirname(__file__), "..")
pytestmark = pytest.mark.xdist_group("lego")      # one worker builds the module fixtures once
ldraw = pytest.importorskip("waldo.render.ldraw")
from waldo.render.ldraw import leocad  # noqa: E402
try:
    LIB = ldraw.Library()
except ldraw.LDrawMissing as e:          # pragma: no cover - set-up installs it
    pytest.skip(f"no LDraw library: {e}", allow_module_level=True)

CASES = [("lamp.json", "3xlarge,1xmedium,1xultrasonic,hip"),
         ("drone.json", "3xlarge,1xmedium,1xultrasonic,hip"),
         ("rigify/basic_human.json", "3xlarge,1xmedium,hip"),
         ("rigify/wolf.json", "3xlarge,1xmedium,hip"),
         ("rigify/shark.json", "2xlarge,2xmedium,hip")]


def _rigmap(tmp_path_factory, arm, elements):
    out = tmp_path_factory.mktemp("rm") / "r.json"
    subprocess.run([sys.executable, "-m", "waldo.assist.cli", "map", os.path.join(ROOT, "examples", arm),
                    "--elements", elements, "-o", str(out)], check=True, capture_output=True, cwd=ROOT)
    rm = json.loads(out.read_text())
    a = json.load(open(os.path.join(ROOT, "examples", arm)))
    parents = {b["name"]: b["parent"] for b in a["bones"]}
    return rm, parents


@pytest.fixture(scope="module")
def props(tmp_path_factory):
    out = []
    for arm, els in CASES:
        rm, parents = _rigmap(tmp_path_factory, arm, els)
        for c in rm["configurations"]:
            try:
                out.append((f"{arm}:{c['name']}", c, design_prop(c, parents=parents)))
            except AssemblyError:
                continue
    return out


def _hub(piece):
    """The motor's output axis (prop frame) from the library's own axle hole of its hub."""
    part = LIB.part(piece.part)
    holes = [c for c in part.connections if c.kind == "axlehole"]
    # the hub is the axle hole nearest the part origin (both EV3 motors have theirs there)
    c = min(holes, key=lambda c: np.linalg.norm(c.position))
    return piece.T[:3, :3] @ np.asarray(c.axis), piece.T[:3, :3] @ np.asarray(c.position) + piece.T[:3, 3]


def _drives(prop, link_id):
    """The motor piece whose hub turns ``link_id`` (the housing is on the parent link)."""
    lk = prop.links[link_id]
    blk = next(b for b in prop.blocks if b.child == link_id)
    return next(prop.pieces[i] for i in blk.pieces if prop.pieces[i].role == "motor"), lk


def _rot_about(axis, point, deg):
    R = Rotation.from_rotvec(np.radians(deg) * np.asarray(axis) / np.linalg.norm(axis)).as_matrix()
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = point - R @ point
    return T


def _posed(prop, readings):
    """Piece poses after turning each motor by its reading: each link's subtree about the hub's axis."""
    order = []

    def walk(lid):
        order.append(lid)
        for k, v in prop.links.items():
            if v.parent == lid:
                walk(k)
    walk("base")
    world = {"base": np.eye(4)}
    for lid in order[1:]:
        lk = prop.links[lid]
        motor, _ = _drives(prop, lid)
        axis, pivot = _hub(motor)
        if axis @ lk.axis < 0:          # the library's axis sign is canonical; the reading turns about +hub
            axis = -axis
        Tp = world[lk.parent]
        world[lid] = Tp @ _rot_about(axis, pivot, readings.get(lk.element, 0.0))
    return world


def _fk(config, readings):
    """World rotation (prop frame) of each bone of a canonical armature (every rest frame BONE_TO_PROP),
    from the rig map's own semantics (docs/formats.md §3.3), composed with scipy."""
    orders = config.get("rotation_orders", {})
    local = {}
    for b, o in orders.items():
        th = [0.0] * len(o)
        for bd in config["bindings"]:
            if bd["bone"] == b and bd["channel"] == "rot" and bd["element"] in readings:
                th[bd["slot"]] = bd.get("sign", 1) * readings[bd["element"]]
        R = np.eye(3)
        for letter, t in zip(o, th):
            R = R @ Rotation.from_euler(letter, t, degrees=True).as_matrix()
        local[b] = BONE_TO_PROP @ R @ BONE_TO_PROP.T
    return local


def test_some_props_are_built(props):
    names = {n.split(":")[0] for n, _, _ in props}
    assert {"lamp.json", "drone.json"} <= names and len(names) >= 4, names


def test_kinematic_proof(props):
    """Turning each motor moves each link as the bone's local rotation, within 1°, over ±90°."""
    checked = 0
    for name, config, prop in props:
        motors = [lk.element for lk in prop.links.values() if lk.element]
        for el in motors:
            for deg in (-90.0, -37.0, 45.0, 90.0):
                world = _posed(prop, {el: deg})
                local = _fk(config, {el: deg})
                lk = next(v for v in prop.links.values() if v.element == el)
                parent_R = world[lk.parent][:3, :3]
                rel = parent_R.T @ world[lk.id][:3, :3]          # the link's turn relative to its parent link
                # the bone's local rotation is shared out over its motors' links (slot order)
                bd = next(b for b in config["bindings"] if b["element"] == el)
                expect = Rotation.from_rotvec(np.radians(bd.get("sign", 1) * deg)
                                              * BONE_TO_PROP[:, "xyz".index(bd["axis"])]).as_matrix()
                err = np.degrees(Rotation.from_matrix(rel @ expect.T).magnitude())
                assert err < 1.0, (name, el, deg, err)
                # and every bone's direction (its y axis) follows forward kinematics of that rotation
                if len(config["rotation_orders"].get(lk.bone, "")) == 1:
                    d_model = rel @ BONE_TO_PROP[:, 1]
                    d_fk = local[lk.bone] @ BONE_TO_PROP[:, 1]
                    ang = np.degrees(np.arccos(np.clip(d_model @ d_fk, -1, 1)))
                    assert ang < 1.0, (name, el, deg, ang)
                checked += 1
    assert checked >= 20


def test_a_motor_on_the_wrong_link_fails_the_proof(props):
    name, config, prop = next(p for p in props if p[0].startswith("lamp.json"))
    lk = prop.links["UpperArm"]
    saved = lk.parent
    lk.parent = "base"                    # as today's booklet had it: the UpperArm motor on the base
    try:
        world = _posed(prop, {prop.links["LowerArm"].element: 60.0})
        # turning LowerArm's motor must carry UpperArm along; with the motor on the base it does not
        turn = np.degrees(Rotation.from_matrix(world["UpperArm"][:3, :3]).magnitude())
        assert turn < 1.0
    finally:
        lk.parent = saved
    world = _posed(prop, {prop.links["LowerArm"].element: 60.0})
    assert abs(np.degrees(Rotation.from_matrix(world["UpperArm"][:3, :3]).magnitude()) - 60.0) < 1e-6


def _placed(piece):
    part = LIB.part(piece.part)
    R, t = piece.T[:3, :3], piece.T[:3, 3]
    return [(c.kind, R @ np.asarray(c.axis), R @ np.asarray(c.start) + t, R @ np.asarray(c.end) + t)
            for c in part.connections]


def _seated(male, hole):
    """A male segment sits in a hole: parallel within 1°, on its axis within 0.5 LDU, overlapping > 4 LDU."""
    _, a, s, e = male
    _, b, hs, he = hole
    if abs(a @ b) < np.cos(np.radians(1.0)):
        return False
    d = np.cross(hs - s, a)
    if np.linalg.norm(d) > 0.5:
        return False
    t = sorted([(hs - s) @ a, (he - s) @ a])
    m = sorted([0.0, (e - s) @ a])
    return min(t[1], m[1]) - max(t[0], m[0]) > 4.0


def test_every_pin_and_axle_sits_in_the_holes_of_the_parts_it_joins(props):
    for name, _, prop in props:
        for j in prop.joins:
            male = [c for c in _placed(prop.pieces[j.piece]) if c[0] in ("pin", "axle")]
            assert male, (name, prop.pieces[j.piece].part)
            for h in j.holds:
                holes = [c for c in _placed(prop.pieces[h]) if c[0] in ("pinhole", "axlehole")]
                ok = any(_seated(m, c) for m in male for c in holes)
                assert ok, (name, prop.pieces[j.piece].part, "not in a hole of", prop.pieces[h].part,
                            prop.pieces[h].role)


def test_axles_lock_in_the_hub_and_the_liftarm(props):
    for name, _, prop in props:
        for j in prop.joins:
            if j.kind != "axle":
                continue
            male = [c for c in _placed(prop.pieces[j.piece]) if c[0] == "axle"]
            locked = [h for h in j.holds if prop.pieces[h].role in ("motor", "liftarm") and any(
                _seated(m, c) for m in male for c in _placed(prop.pieces[h]) if c[0] == "axlehole")]
            assert {prop.pieces[h].role for h in locked} == {"motor", "liftarm"}, name


def test_every_link_is_one_connected_component(props):
    for name, _, prop in props:
        for lid in prop.links:
            members = set(prop.link_pieces(lid))
            adj = {i: set() for i in members}
            for j in prop.joins:
                group = [i for i in (j.piece, *j.holds) if i in members]
                for a in group:
                    adj[a] |= set(group) - {a}
            start = next(iter(members))
            seen, todo = {start}, [start]
            while todo:
                for n in adj[todo.pop()] - seen:
                    seen.add(n)
                    todo.append(n)
            assert seen == members, (name, lid, [prop.pieces[i].part for i in members - seen])


def test_every_part_and_colour_resolves_in_the_library(props):
    for name, _, prop in props:
        for p in prop.pieces:
            part = LIB.part(p.part)
            assert not part.missing, (p.part, part.missing)
            assert len(part.triangles) > 0
            assert LIB.colour_known(p.colour), p.colour


def test_the_mpd_reads_back_with_every_placement(props, tmp_path):
    name, _, prop = props[0]
    path = tmp_path / "prop.mpd"
    path.write_text(write_mpd(prop, "prop"))
    model = LIB.read_model(path)
    assert not model.missing and model.bad_lines == 0
    assert len(model.placements) == len(prop.pieces)
    assert model.steps == len(prop.blocks)
    ours = sorted((p.part, tuple(np.round(to_ldraw(p.T)[:3, 3], 3))) for p in prop.pieces)
    theirs = sorted((pl.part.replace(".dat", ""), tuple(np.round(pl.matrix[:3, 3], 3))) for pl in model.placements)
    assert ours == theirs


@pytest.mark.skipif(not leocad.leocad_available(), reason="LeoCAD is not installed")
def test_leocad_places_every_part_where_waldo_does(props, tmp_path):
    name, _, prop = next(p for p in props if p[0].startswith("lamp.json"))
    path = tmp_path / "prop.mpd"
    path.write_text(write_mpd(prop, "prop"))
    boxes = leocad.leocad_export_obj(path, lib=str(LIB.root.resolve()))
    assert len(boxes) == len(prop.pieces)
    ours = []
    for p in prop.pieces:
        tri = LIB.part(p.part).triangles.reshape(-1, 3)
        M = to_ldraw(p.T)
        v = tri @ M[:3, :3].T + M[:3, 3]
        ours.append((v.min(0), v.max(0)))
    unmatched = list(range(len(ours)))
    for _, _, lo, hi in boxes:
        k = min(unmatched, key=lambda i: np.abs(ours[i][0] - lo).max() + np.abs(ours[i][1] - hi).max())
        assert np.abs(ours[k][0] - lo).max() < 0.5 and np.abs(ours[k][1] - hi).max() < 0.5, (lo, hi, ours[k])
        unmatched.remove(k)


def test_assemble_writes_the_model_the_parts_list_and_the_pictures(tmp_path_factory, tmp_path):
    import xml.etree.ElementTree as ET
    from waldo.assist.cli import main
    rm, _ = _rigmap(tmp_path_factory, "lamp.json", "3xlarge,1xmedium,hip")
    path = tmp_path / "lamp.rigmap.json"
    path.write_text(json.dumps(rm))
    out = tmp_path / "booklet"
    assert main(["assemble", str(path), "--armature", os.path.join(ROOT, "examples", "lamp.json"), "-o", str(out)]) == 0
    model = LIB.read_model(out / "prop.mpd")
    assert not model.missing and model.steps >= 5
    items = ET.parse(out / "parts.xml").getroot().findall("ITEM")
    assert sum(int(i.find("MINQTY").text) for i in items) == len(model.placements)
    ids = {i.find("ITEMID").text for i in items}
    assert {"95646c01", "95658c01", "99455c01", "2780", "60483"} <= ids
    page = (out / "lego.html").read_text()
    pics = sorted(out.glob("lego_step_*.png"))
    assert len(pics) == model.steps and all(p.name in page for p in pics)


@pytest.fixture(scope="module")
def clear_props(tmp_path_factory):
    """Props designed with the clearance search (lamp, Drone, two basic_human configurations)."""
    from waldo.assist.assembly.lego.clearance import block_checker
    from waldo.assist.assembly.lego.solid import Solids
    solids = Solids(LIB)
    out = []
    for arm, els, n in (("lamp.json", "3xlarge,1xmedium,1xultrasonic,hip", 1),
                        ("drone.json", "3xlarge,1xmedium,1xultrasonic,hip", 2),
                        ("rigify/basic_human.json", "3xlarge,1xmedium,hip", 2)):
        rm, parents = _rigmap(tmp_path_factory, arm, els)
        for c in rm["configurations"][:n]:
            out.append((f"{arm}:{c['name']}", c, design_prop(c, parents=parents, checker=block_checker(solids))))
    return out, solids


def test_no_two_parts_interpenetrate_at_rest_or_over_each_joints_sweep(clear_props):
    from waldo.assist.assembly.lego.clearance import clashes
    props, solids = clear_props
    for name, _, prop in props:
        found = clashes(prop, solids, sweep=(-87.0, -64.0, -33.0, -4.0, 17.0, 55.0, 86.0))
        assert not found, (name, [(lk, deg, prop.pieces[i].part, prop.pieces[k].part)
                                  for lk, deg, i, k, _ in found[:5]])


def test_the_interpenetration_test_sees_a_motor_pushed_into_a_beam(clear_props):
    from waldo.assist.assembly.lego.clearance import clashes
    props, solids = clear_props
    name, _, prop = props[0]
    i = next(k for k, p in enumerate(prop.pieces) if p.role == "motor")
    pin = next(j for j in prop.joins if j.kind == "pin" and i in j.holds)
    beam = next(h for h in pin.holds if h != i)
    # push the housing 8 LDU along the pin, towards the beam it is pinned to
    towards = prop.pieces[beam].T[:3, 3] - prop.pieces[pin.piece].T[:3, 3]
    axis = prop.pieces[pin.piece].T[:3, 0]
    step = 8.0 * np.sign(towards @ axis) * axis
    saved = prop.pieces[i].T.copy()
    try:
        prop.pieces[i].T[:3, 3] += step
        assert clashes(prop, solids, only=[i], sweep=())
    finally:
        prop.pieces[i].T = saved
    assert not clashes(prop, solids, sweep=())


def test_tags_layout_prop_model_and_sheet(clear_props, tmp_path):
    """Every link carries a tag on a panel pinned to it; the layout and prop model read back with the
    project's own readers; the sheet prints each tag at its true size (measured on the page)."""
    import cv2
    from PIL import Image
    from waldo.assist.assembly.lego.output import write_lego
    from waldo.assist.assembly.lego.tags import TAG_M, brick_frames
    from waldo.assist.registration.model import load_prop
    from waldo.capture.tags import load_layout
    props, solids = clear_props
    name, _, prop = props[0]
    assert set(prop.tags) == set(prop.links), prop.notes
    write_lego(prop, tmp_path, name="lamp", pictures=False)
    layout = load_layout(tmp_path / "layout.json")
    model = load_prop(tmp_path / "prop_lego.json")
    assert set(model.bricks) == {("base" if v.element is None else v.element) for v in prop.links.values()}
    # each tag lies on its panel's outer face: the panel's own pin holes are 10 LDU under the tag plane
    frames = brick_frames(prop)
    for link, t in prop.tags.items():
        panel = next(prop.pieces[i] for i in prop.link_pieces(link) if prop.pieces[i].role == "tag panel")
        holes = [c for c in _placed(panel) if c[0] == "pinhole" and abs(c[1] @ t["T_prop_tag"][:3, 2]) > 0.999]
        n = t["T_prop_tag"][:3, 2]
        depth = [(t["T_prop_tag"][:3, 3] - (s + e) / 2) @ n for _, _, s, e in holes]
        assert holes and all(abs(d - 10.25) < 0.01 for d in depth), depth
    # the sheet: 300 dpi, each black square TAG_M wide
    img = Image.open(tmp_path / "tags.png")
    assert tuple(round(x) for x in img.info["dpi"]) == (300, 300)
    page = np.asarray(img.convert("L"))
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11))
    corners, ids, _ = det.detectMarkers(page)
    assert sorted(int(i) for i in ids.ravel()) == sorted(t["id"] for t in prop.tags.values())
    for c in corners:
        edge_mm = np.linalg.norm(c[0][1] - c[0][0]) / 300 * 25.4
        assert abs(edge_mm - TAG_M * 1000) < 0.3, edge_mm
    # and the layout puts each tag there: brick frame (metres) times T_brick_tag = the tag's pose in the prop
    for link, t in prop.tags.items():
        bl = layout["base" if prop.links[link].element is None else prop.links[link].element]
        (tg,) = bl.tags
        T = frames[link] @ tg.T_brick_tag
        assert tg.id == t["id"] and np.allclose(T[:3, 3], t["T_prop_tag"][:3, 3] * 0.0004, atol=1e-9)
        assert np.allclose(T[:3, :3], t["T_prop_tag"][:3, :3], atol=1e-9)


@pytest.mark.skipif(not leocad.leocad_available(), reason="LeoCAD is not installed")
def test_leocad_renders_every_step(clear_props, tmp_path):
    """LeoCAD (an independent LDraw program) draws each main step of prop.mpd: every picture shows parts,
    and each step adds to the one before (its picture differs)."""
    import cv2
    props, _ = clear_props
    name, _, prop = props[0]
    path = tmp_path / "prop.mpd"
    path.write_text(write_mpd(prop, "prop"))
    prev = None
    for k in range(1, len(prop.blocks) + 1):
        png = tmp_path / f"s{k}.png"
        leocad.leocad_render(path, png, step=k, width=320, height=240, lib=str(LIB.root.resolve()))
        img = cv2.imread(str(png))
        bg = np.median(img.reshape(-1, 3), axis=0)
        fg = np.abs(img.astype(int) - bg).sum(axis=2) > 40
        assert fg.mean() > 0.01, k
        if prev is not None:       # the step's new parts show: at least a few dozen pixels change
            assert (np.abs(img.astype(int) - prev).sum(axis=2) > 40).sum() >= 30, k
        prev = img.astype(int)
