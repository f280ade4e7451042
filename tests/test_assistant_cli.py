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
