"""Shared by the assistant's browser tests: the lamp's rig map, and the page in Debian's chromium."""
import contextlib
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"


def lamp_rigmap(folder) -> dict:
    """The lamp's rig map (3 large motors, 1 medium, the hip) written by ``waldo map`` into ``folder``."""
    from waldo.assist.cli import main
    path = Path(folder) / "lamp.rigmap.json"
    assert main(["map", str(ROOT / "examples" / "lamp.json"), "--elements", "3xlarge,1xmedium,hip",
                 "-o", str(path)]) == 0
    return json.loads(path.read_text())


@contextlib.contextmanager
def open_page(url, viewport=None, timeout_ms=20000):
    """The assistant's page at ``url`` in headless chromium, once it has shown two frames."""
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        ctx = b.new_context(bypass_csp=True, **({"viewport": viewport} if viewport else {}))
        pg = ctx.new_page()
        pg.goto(url)
        pg.wait_for_function("window.waldo && window.waldo.shown > 1", timeout=timeout_ms)
        try:
            yield pg
        finally:
            b.close()
