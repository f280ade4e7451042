"""The LDraw reader on small hand-written libraries and documents (no real library needed).

Expected values are worked out by hand from the LDraw file format spec: the type-1 matrix,
BFC winding (CCW/CW, INVERTNEXT, a negative determinant), colour 16/24 inheritance, direct
colours, MPD sub-files resolved inside the document first, ``0 STEP``.
"""
import numpy as np
import pytest

from waldo.render.ldraw import Library, LDrawMissing, find_library
from waldo.render.ldraw import library as L
from waldo.render.ldraw.parse import parse_file, split_mpd

LDCONFIG = """0 LDraw.org Configuration File
0 !COLOUR Black   CODE   0   VALUE #1B2A34   EDGE #808080
0 !COLOUR Red     CODE   4   VALUE #B40000   EDGE #333333
0 !COLOUR Trans_Clear CODE 47 VALUE #FCFCFC EDGE #C3C3C3 ALPHA 128
0 !COLOUR Main_Colour CODE  16 VALUE #FFFF80   EDGE #333333
0 !COLOUR Edge_Colour CODE  24 VALUE #7F7F7F   EDGE #333333
"""
TRI = "0 BFC CERTIFY CCW\n3 16 0 0 0 1 0 0 0 0 1\n2 24 0 0 0 1 0 0\n"
TRI_CW = "0 BFC CERTIFY CW\n3 16 0 0 0 1 0 0 0 0 1\n"
WIDGET = """0 Test Widget
0 Name: Widget.dat
0 !LDRAW_ORG Part
0 BFC CERTIFY CCW
1 16 0 0 0 1 0 0 0 1 0 0 0 1 s\\Sub.dat
0 BFC INVERTNEXT
1 4 10 0 0 1 0 0 0 1 0 0 0 1 tri.dat
1 16 20 0 0 -1 0 0 0 1 0 0 0 1 TRI.DAT
1 16 30 0 0 1 0 0 0 1 0 0 0 1 tricw.dat
4 0x2FF8000 0 5 0 1 5 0 1 5 1 0 5 1
1 16 0 0 0 1 0 0 0 1 0 0 0 1 nothere.dat
this line is not LDraw
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("ldraw")
    (root / "p").mkdir()
    (root / "parts" / "s").mkdir(parents=True)
    (root / "LDConfig.ldr").write_text(LDCONFIG)
    (root / "p" / "tri.dat").write_text(TRI)
    (root / "p" / "tricw.dat").write_text(TRI_CW)
    (root / "parts" / "s" / "sub.dat").write_text("0 BFC CERTIFY CCW\n1 16 0 0 0 1 0 0 0 1 0 0 0 1 tri.dat\n")
    (root / "parts" / "Widget.dat").write_text(WIDGET)
    return Library(root, disk_cache=False)


def test_find_library_order_and_message(tmp_path, monkeypatch):
    env, venv_lib, system = tmp_path / "env", tmp_path / "repo" / ".venv" / "share" / "ldraw", tmp_path / "sys"
    for d in (env, venv_lib, system):
        d.mkdir(parents=True)
        (d / "LDConfig.ldr").write_text(LDCONFIG)
    monkeypatch.setattr(L, "SYSTEM_DIR", system)
    monkeypatch.setenv("LDRAWDIR", str(env))
    assert find_library(tmp_path / "repo") == env
    monkeypatch.setenv("LDRAWDIR", str(tmp_path / "nothing"))       # no LDConfig.ldr there: ignored
    assert find_library(tmp_path / "repo") == venv_lib
    assert find_library(tmp_path / "other") == system
    (system / "LDConfig.ldr").unlink()
    with pytest.raises(LDrawMissing) as e:
        find_library(tmp_path / "other")
    msg = str(e.value)
    assert "\n" not in msg and "make deps" in msg and "LDRAWDIR" in msg


def test_part_flattening_bfc_colours_and_missing(tiny):
    p = tiny.part("WIDGET")             # any case, with or without .dat
    assert p is tiny.part("widget.dat")
    assert p.title == "Test Widget"
    # the triangle (0,0,0) (1,0,0) (0,0,1): (b-a)x(c-a) = (0,-1,0), i.e. up in LDraw's frame
    want = {  # centroid x -> (normal y, colour code)
        1 / 3: (-1.0, 16),               # through s\sub.dat: CCW, kept
        10 + 1 / 3: (1.0, 4),            # INVERTNEXT: inside out, in its own colour 4
        20 - 1 / 3: (-1.0, 16),          # mirrored in x (det < 0): winding flipped, still up
        30 + 1 / 3: (1.0, 16),           # certified CW: the same points face down
    }
    tri_rows = [i for i in range(len(p.triangles)) if abs(p.triangles[i, :, 1]).max() == 0]
    assert len(tri_rows) == 4
    for i in tri_rows:
        cx = float(p.triangles[i, :, 0].mean())
        key = min(want, key=lambda k: abs(k - cx))
        assert abs(key - cx) < 1e-6
        assert p.normals[i, 1] == pytest.approx(want[key][0])
        assert p.colours[i] == want[key][1]
        assert p.certified[i]
    quad = [i for i in range(len(p.triangles)) if p.triangles[i, 0, 1] == 5]
    assert len(quad) == 2 and all(p.colours[i] == 0x2FF8000 for i in quad)
    assert tiny.rgb(0x2FF8000) == pytest.approx((1.0, 128 / 255, 0.0))
    assert p.missing == {"nothere.dat"}
    assert p.bbox.tolist() == [[0, 0, 0], [31, 5, 1]]
    # edges: tri.dat's line in 24 stays "edge of the placement colour"; under colour 4 it is red's edge
    red_edge = [c for c in p.edge_colours if c != 24]
    assert len(p.edges) == 3 and len(red_edge) == 1     # tricw.dat has no line
    assert tiny.rgb(int(red_edge[0])) == pytest.approx((0x33 / 255,) * 3)
    assert tiny.rgb(24, 0) == pytest.approx((0x80 / 255,) * 3)      # black's edge is #808080


def test_colours(tiny):
    assert tiny.colours[4].name == "Red"
    assert tiny.rgb(4) == pytest.approx((0xB4 / 255, 0, 0))
    assert tiny.rgb(16, 4) == tiny.rgb(4)
    assert tiny.colours[47].alpha == pytest.approx(128 / 255)
    assert tiny.rgb(999) == (0.5, 0.5, 0.5) and 999 in tiny.unknown_colours


MPD = """0 FILE Main.ldr
0 Main
1 4 100 0 0 1 0 0 0 1 0 0 0 1 sub.ldr
0 STEP
1 16 0 -24 0 0 0 1 0 1 0 -1 0 0 SUB.LDR
1 0 0 0 50 1 0 0 0 1 0 0 0 1 inline.dat
0 STEP
1 16 0 0 0 1 0 0 0 1 0 0 0 1 missing_sub.ldr
0 NOFILE
0 FILE sub.ldr
0 Sub-model
1 16 5 0 0 1 0 0 0 1 0 0 0 1 widget.dat
0 NOFILE
0 FILE inline.dat
0 Inline part
0 !LDRAW_ORG Unofficial_Part
3 16 0 0 0 1 0 0 0 0 1
0 NOFILE
"""


def test_mpd_model(tiny):
    m = tiny.read_model(text=MPD)
    assert m.steps == 3
    assert [(p.part, p.colour, p.step) for p in m.placements] == [
        ("widget.dat", 4, 0), ("widget.dat", 16, 1), ("inline.dat", 0, 1)]
    # sub.ldr places widget at x=5; placed at x=100: widget at (105, 0, 0), identity rotation
    assert np.allclose(m.placements[0].matrix[:3, 3], [105, 0, 0])
    # second: rotation R = [[0,0,1],[0,1,0],[-1,0,0]] then +(0,-24,0): R @ (5,0,0) = (0,0,-5)
    R = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    assert np.allclose(m.placements[1].matrix[:3, :3], R)
    assert np.allclose(m.placements[1].matrix[:3, 3], [0, -24, -5])
    assert m.missing == {"nothere.dat", "missing_sub.ldr"}
    assert tiny.part("inline.dat").triangles.shape == (1, 3, 3)


def test_split_mpd_and_bad_lines():
    files = split_mpd("0 FILE a.ldr\n1 16 0 0 0 1 0 0 0 1 0 0 0 1 b.ldr\n0 NOFILE\njunk\n0 FILE b.ldr\n3 4 0 0 0 1 0 0 0 1 0\n")
    assert [n for n, _ in files] == ["a.ldr", "b.ldr"]
    f = parse_file("3 4 0 0 0 1 0 0\n1 16 x 0 0 1 0 0 0 1 0 0 0 1 a.dat\n5 24 0 0 0 1 1 1 0 0 0 1 0 0\n")
    assert f.bad_lines == 2 and not f.tris and not f.refs


def test_model_next_to_its_files_and_unknown_colours(tiny, tmp_path):
    (tmp_path / "Arm.ldr").write_bytes(b"\xef\xbb\xbf1 16 0 -8 0 1 0 0 0 1 0 0 0 1 widget.dat\r\n")  # BOM, CRLF
    (tmp_path / "top.ldr").write_text("0 Top\n1 4 0 0 0 1 0 0 0 1 0 0 0 1 arm.ldr\n1 777 0 0 0 1 0 0 0 1 0 0 0 1 widget.dat\n")
    m = tiny.read_model(tmp_path / "top.ldr")
    assert [(p.part, p.colour) for p in m.placements] == [("widget.dat", 4), ("widget.dat", 777)]
    assert np.allclose(m.placements[0].matrix[:3, 3], [0, -8, 0])
    assert m.unknown_colours == {777}
    assert tiny.find("../LDConfig.ldr") is None and tiny.find("p/../../x.dat") is None
