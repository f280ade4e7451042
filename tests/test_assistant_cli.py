"""`waldo assist` from the command line: bad input is one `waldo:` line and exit 2; a run serves its page."""
import json
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from waldo.assist.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rigmap(tmp_path_factory):
    path = tmp_path_factory.mktemp("acli") / "lamp.rigmap.json"
    assert main(["map", str(ROOT / "examples" / "lamp.json"), "--elements", "3xlarge,1xmedium,hip",
                 "-o", str(path)]) == 0
    return path


@pytest.mark.parametrize("extra", [["--camera", "scene:/nonexistent.json"], ["--camera", "/nonexistent.oni"],
                                   ["--camera", "{dir}", "--layout", "/nonexistent.json"],
                                   ["--blender", "127.0.0.1:11000"]])
def test_bad_input_is_one_line_and_exit_2(rigmap, extra, capsys, monkeypatch, tmp_path):
    monkeypatch.delenv("WALDO_TOKEN", raising=False)
    extra = [x.replace("{dir}", str(tmp_path)) for x in extra]
    assert main(["assist", str(rigmap), "--no-browser", "--duration", "0"] + extra) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("waldo: ")


def test_a_run_serves_its_page_with_the_token_only(rigmap):
    p = subprocess.Popen([sys.executable, "-m", "waldo.assist.cli", "assist", str(rigmap), "--brick", "sim",
                          "--no-browser", "--duration", "20"], stdout=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        assert line.startswith("waldo assist: open http://127.0.0.1:"), line
        url = line.split("open ", 1)[1].strip()
        page = urllib.request.urlopen(url, timeout=10).read().decode()
        assert "<canvas" in page and "http" not in page.replace("http-equiv", "")
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(url.split("?")[0], timeout=10)
        assert e.value.code == 403
    finally:
        p.terminate()
        p.wait(10)


@pytest.mark.skipif(not (ROOT / ".venv/share/ldraw/parts").is_dir() and not Path("/usr/share/ldraw/parts").is_dir(),
                    reason="the LDraw part library is not installed (make ldraw)")
def test_lego_run_shows_the_booklets_parts_as_its_ghost(rigmap, tmp_path):
    """``waldo assist --lego``: the ghost is the LEGO booklet's own design (``waldo assemble -o`` wrote the same
    prop.mpd), drawn as real parts over a rendered scene of the LEGO prop with its base built."""
    import asyncio

    import aiohttp

    from waldo.assist.assembly import make_plan
    from waldo.assist.assembly.lego.mpd import write_mpd
    from waldo.assist.assistant.scenes import LegoScenes
    from waldo.assist.commands.assemble import lego_design
    from waldo.mapping.rigmap import load_rigmap
    booklet = tmp_path / "booklet"
    assert main(["assemble", str(rigmap), "-o", str(booklet)]) == 0
    doc = load_rigmap(str(rigmap))
    prop, lib = lego_design(doc, None)
    assert (booklet / "prop.mpd").read_text() == write_mpd(prop, doc["configurations"][0]["name"])
    import numpy as np
    at = LegoScenes(prop, make_plan(doc, None), lib)           # the camera where the base's tag panel faces
    T_tag = at.frames["base"] @ np.asarray(at.tags["base"]["T_brick_tag"], float)
    eye = T_tag[:3, 3] + 0.35 * T_tag[:3, 2] + [0.0, 0.0, 0.1]
    scenes = LegoScenes(prop, make_plan(doc, None), lib, eye=tuple(eye), target=tuple(T_tag[:3, 3]))
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(scenes.doc(built=scenes.built_upto(1))))
    p = subprocess.Popen([sys.executable, "-m", "waldo.assist.cli", "assist", str(rigmap), "--lego",
                          "--camera", f"scene:{scene}", "--layout", str(booklet / "layout.json"), "--brick", "sim",
                          "--no-browser", "--duration", "60"], stdout=subprocess.PIPE, text=True)
    try:
        url = p.stdout.readline().split("open ", 1)[1].strip()
        port, token = url.split(":")[2].split("/")[0], url.split("token=")[1]

        async def ghost():
            async with aiohttp.ClientSession() as s:
                async with s.ws_connect(f"ws://127.0.0.1:{port}/ws?token={token}",
                                        headers={"Origin": f"http://127.0.0.1:{port}"}, max_msg_size=0) as ws:
                    await ws.send_str(json.dumps({"action": "next"}))     # step 2: the first motor on the base
                    t0 = time.monotonic()
                    while time.monotonic() - t0 < 40:
                        m = await ws.receive(timeout=10)
                        st = json.loads(m.data) if m.type == aiohttp.WSMsgType.TEXT else {}
                        if st.get("step") == 2 and (st.get("ghost") or {}).get("kind"):
                            return st["ghost"]
        g = asyncio.run(ghost())
        assert g is not None and g["kind"] == "lego" and g["on"] == "base"
    finally:
        p.terminate()
        p.wait(10)
