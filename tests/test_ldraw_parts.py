"""Real parts of the LDraw library: dimensions and connection points against published facts.

Facts used: the LDraw spec's units (1 stud = 20 LDU pitch, a brick 24 LDU high, a stud 4 LDU
high), the parts' published sizes (beam 7: 7 holes on a 1-stud pitch, 1 stud thick; pin 2780:
2 studs long; axle 6: 6 studs; axle 2 notched), and positions read by hand from the .dat text
(named at each test).  Skipped when no LDraw library is installed (`make deps`).
"""
import numpy as np
import pytest

from ldraw_fixtures import lib  # noqa: F401  (fixture)
from waldo.render.ldraw import Library




def conns(part, kind):
    return [c for c in part.connections if c.kind == kind]


def test_brick_2x4_size_and_outward_normals(lib):
    p = lib.part("3001")
    assert p.missing == frozenset() and p.certified.all()
    # 2 x 4 studs = 40 x 80 LDU; 24 high below the top face y=0, studs 4 LDU above it
    assert p.bbox.tolist() == [[-40, -4, -20], [40, 24, 20]]
    t = p.triangles.astype(float)
    stud_tops = np.all(np.abs(t[:, :, 1] + 4) < 1e-4, axis=1)
    right_side = np.all(np.abs(t[:, :, 0] - 40) < 1e-4, axis=1)
    assert stud_tops.sum() > 0 and right_side.sum() > 0
    assert np.allclose(p.normals[stud_tops], [0, -1, 0], atol=1e-5)      # -y is up
    assert np.allclose(p.normals[right_side], [1, 0, 0], atol=1e-5)
    assert lib.part("3001.DAT") is p                                      # cached


def test_beam_7_holes(lib):
    p = lib.part("32524")
    holes = conns(p, "pinhole")
    assert len(holes) == 7 and not conns(p, "axlehole")
    # 32524.dat: beamhole.dat at z = -60, -40, ..., 40 and a peghole.dat pair at z = 60; all on x = y = 0
    assert sorted(c.position[2] for c in holes) == [-60, -40, -20, 0, 20, 40, 60]
    for c in holes:
        assert c.position[0] == pytest.approx(0) and c.position[1] == pytest.approx(0)
        assert np.allclose(c.axis, [0, 1, 0])
        assert c.length == pytest.approx(20)           # the beam is one stud thick: y from -10 to 10
        assert sorted((c.start[1], c.end[1])) == pytest.approx([-10, 10])


def test_pins_and_axles(lib):
    pin = conns(lib.part("2780"), "pin")
    assert len(pin) == 1 and pin[0].length == pytest.approx(40)        # a 2-stud pin joins two beams
    assert np.allclose(pin[0].position, 0) and np.allclose(pin[0].axis, [1, 0, 0])
    assert conns(lib.part("6558"), "pin")[0].length == pytest.approx(60)   # 3L pin
    for name, studs in (("3706", 6), ("32062", 2), ("4519", 3)):
        a = conns(lib.part(name), "axle")
        assert len(a) == 1, name
        assert a[0].length == pytest.approx(20 * studs), name
        assert not conns(lib.part(name), "axlehole"), name


def test_motor_hubs(lib):
    large = lib.part("95658")
    assert large.missing == frozenset()
    # 54725.dat: axl2hole.dat scaled 30 along x from the origin; 99617c01.dat mirrors it in x
    hub = [c for c in conns(large, "axlehole") if np.allclose(c.position, 0)]
    assert len(hub) == 1 and np.allclose(hub[0].axis, [1, 0, 0]) and hub[0].length == pytest.approx(60)
    # 54725.dat: pin-radius cylinders at (y, z) = (+-20, 0), (0, +-20), x from 12 to 28 (and mirrored)
    hub_pins = [c for c in conns(large, "pinhole") if abs(c.position[2]) <= 20 and abs(c.position[1]) <= 20]
    got = sorted((round(c.position[0]), round(c.position[1]), round(c.position[2])) for c in hub_pins)
    assert got == sorted((sx * 20, y, z) for sx in (-1, 1) for y, z in ((20, 0), (-20, 0), (0, 20), (0, -20)))
    medium = lib.part("99455")
    # 99543.dat: axlehole.dat at the origin, its y axis along z, scaled 20
    out = [c for c in conns(medium, "axlehole") if np.allclose(c.axis, [0, 0, 1])]
    assert len(out) == 1 and np.allclose(out[0].start, [0, 0, 0]) and np.allclose(out[0].end, [0, 0, 20])


def test_ev3_brick_holes_are_symmetric(lib):
    p = lib.part("95646")
    holes = np.array([c.position for c in conns(p, "pinhole")])
    assert len(holes) >= 16
    mirrored = holes * [-1, 1, 1]            # the brick is left-right symmetric (x = 0 plane)
    d = np.linalg.norm(holes[:, None] - mirrored[None], axis=2).min(axis=1)
    assert d.max() < 0.5


def test_sensors_pin_axle_pin_row(lib):
    # the EV3 sensors' mounting face: pin hole, axle hole, pin hole on a 1-stud pitch, axis x
    for name in ("99380", "95648", "95652"):
        p = lib.part(name)
        row = [c for c in p.connections if np.allclose(c.axis, [1, 0, 0]) and abs(c.position[1]) < 1e-6
               and abs(c.position[0]) < 1e-6]
        assert sorted((c.position[2], c.kind) for c in row) == [(-20, "pinhole"), (0, "axlehole"), (20, "pinhole")], name


def test_disk_cache_round_trip(lib, tmp_path, monkeypatch):
    monkeypatch.setenv("WALDO_LDRAW_CACHE", str(tmp_path))
    fresh = Library(lib.root).part("99455")           # flattened, then written to tmp_path
    assert len(list(tmp_path.glob("*.npz"))) == 1
    again = Library(lib.root).part("99455")           # read back from disk
    off = Library(lib.root, disk_cache=False).part("99455")
    for p in (again, off):
        assert np.array_equal(p.triangles, fresh.triangles) and np.array_equal(p.colours, fresh.colours)
        assert np.array_equal(p.certified, fresh.certified) and np.array_equal(p.edges, fresh.edges)
        assert p.connections == fresh.connections and p.title == fresh.title


def test_placed_connections(lib):
    # the pin of the LeoCAD test: its own x axis turned onto y, centred at (0, -10, 60)
    M = np.eye(4)
    M[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    M[:3, 3] = (0, -10, 60)
    (pin,) = lib.connections(("2780", 0, M))
    assert np.allclose(pin.axis, [0, 1, 0]) and np.allclose(pin.start, [0, -30, 60]) and np.allclose(pin.end, [0, 10, 60])


def test_liftarm_2_through_its_sub_part(lib):
    # 60483.dat is only s\60483s01.dat, which places axlehol4.dat at the origin (y from -10, scaled 20)
    # and connhole.dat at z = 20: an axle hole and a pin hole one stud apart, both along y
    got = sorted((c.kind, c.position) for c in lib.part("60483").connections)
    assert got == [("axlehole", (0, 0, 0)), ("pinhole", (0, 0, 20))]
