"""Every shell command block of README.md runs as written (issue 12 item 4).

The blocks are the README's indented code blocks.  Each one runs in order, with ``bash -e``, in one
temporary copy of what it reads (``examples/``, the Makefile; ``.venv`` is the checkout's), so what one
block writes (``lamp.rigmap.json``) is there for the next and nothing lands in the checkout.

A marker comment on the line before a block says what it needs, and nothing else is exempt:

``<!-- readme-test: hardware WHAT -->``
    needs real hardware: skipped, and counted (the test prints the count).
``<!-- readme-test: blender -->``
    needs Blender with the live link started: the test stands in for Blender with the real live-link
    server (``waldo.blender.livelink.server``, what the extension runs) on its default port, taking the
    token from the block's ``WALDO_TOKEN=``.
``<!-- readme-test: ctrl-c after N s -->``
    runs until Ctrl-C: the test presses it (SIGINT to the block's processes) N seconds after the
    block is at work (for a ``blender`` block: once the stand-in Blender has had 10 poses).

A block made only of ``make TARGET`` lines (``make demo`` installs the Debian packages and the venv and
takes minutes) is checked with ``make -n TARGET``: the target exists and make can plan it.
"""
import os
import re
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MARK = re.compile(r"<!--\s*readme-test:\s*(.*?)\s*-->")

pytestmark = pytest.mark.xdist_group("ev3-udp")     # the README's ev3-sim beacons on UDP 3015


def readme_blocks(text):
    """The indented code blocks of a Markdown text: ``(first line number, code, markers)``.

    An indented block starts after a blank line with a line indented by 4 spaces and runs to the
    last indented line before a non-indented one; markers are the ``readme-test`` comments of the
    line just before its blank line.
    """
    lines = text.split("\n")
    blocks, i, in_fence = [], 0, False
    while i < len(lines):
        ln = lines[i]
        if ln.lstrip().startswith("```"):
            in_fence = not in_fence
        start = ln.startswith("    ") and ln.strip() and not in_fence and (i == 0 or not lines[i - 1].strip())
        if start:
            j = i
            while j < len(lines) and (lines[j].startswith("    ") or not lines[j].strip()):
                j += 1
            while not lines[j - 1].strip():
                j -= 1
            code = "\n".join(x[4:] for x in lines[i:j])
            marks = MARK.findall(lines[i - 2]) if i >= 2 else []
            blocks.append((i + 1, code, marks))
            i = j
            continue
        i += 1
    return blocks


def _commands(code):
    return [ln.strip() for ln in code.splitlines() if ln.strip() and not ln.strip().startswith("#")]


def _make_only(code):
    return all(re.fullmatch(r"make [A-Za-z_-]+(\s+#.*)?", c) for c in _commands(code))


class _StandInBlender:
    """The extension's live-link server on its default address, ticked as Blender's timer does."""

    def __init__(self, token):
        from waldo.blender.livelink.server import LiveLinkServer
        self.applied = []
        self.server = LiveLinkServer(token, self.applied.append)
        self.server.start()
        self.stop_flag = threading.Event()
        self.thread = threading.Thread(target=self._tick, daemon=True)
        self.thread.start()

    def _tick(self):
        while not self.stop_flag.is_set():
            self.server.tick()
            time.sleep(0.005)

    def stop(self):
        self.stop_flag.set()
        self.thread.join(5)
        self.server.stop()


def _run_block(code, cwd, left, ctrl_c_after=None, limit=40, ready=None):
    """Run one block with ``bash -e`` in its own process group; output to files (a background job
    keeps a pipe open).  With ``ctrl_c_after``, Ctrl-C is pressed that many seconds after ``ready()``
    first holds (at most ``limit`` s).  Returns ``(exit status, stdout, stderr, interrupted)``."""
    env = dict(os.environ)
    env.pop("WALDO_TOKEN", None)
    with tempfile.TemporaryFile("w+") as fo, tempfile.TemporaryFile("w+") as fe:
        p = subprocess.Popen(["bash", "-e", "-c", code], cwd=cwd, env=env, stdout=fo, stderr=fe, text=True,
                             start_new_session=True)
        left.append(p.pid)              # what it leaves in the background (ev3-sim &) runs on, as in a terminal
        interrupted = False
        try:
            if ctrl_c_after is not None:
                t0 = time.monotonic()
                while p.poll() is None and not (ready or (lambda: True))() and time.monotonic() - t0 < limit:
                    time.sleep(0.1)
            p.wait(timeout=ctrl_c_after or limit)
        except subprocess.TimeoutExpired:
            if ctrl_c_after is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
            else:
                os.killpg(p.pid, signal.SIGINT)          # the user's Ctrl-C reaches the foreground job
                interrupted = True
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait()
                    interrupted = None
        fo.seek(0)
        fe.seek(0)
        out, err = fo.read(), fe.read()
    if ctrl_c_after is None and p.returncode == -signal.SIGKILL:
        pytest.fail(f"README block did not finish in {limit} s:\n{code}\n{out[-2000:]}\n{err[-2000:]}")
    if interrupted is None:
        pytest.fail(f"README block did not stop on Ctrl-C:\n{code}\n{out[-2000:]}\n{err[-2000:]}")
    return p.returncode, out, err, interrupted


def test_readme_blocks_are_found():
    blocks = readme_blocks(README.read_text(encoding="utf-8"))
    cmds = [c for _, code, _ in blocks for c in _commands(code)]
    assert any(c.startswith("make demo") for c in cmds)
    assert sum(".venv/bin/waldo" in c for c in cmds) >= 4
    # the parser against a known text
    sample = "text\n\n    one\n    two\n\n    three\nafter\n\n<!-- readme-test: hardware EV3 -->\n\n    four\n"
    assert readme_blocks(sample) == [(3, "one\ntwo\n\nthree", []), (11, "four", ["hardware EV3"])]


def test_every_readme_command_block_runs_as_written(tmp_path, capsys):
    blocks = readme_blocks(README.read_text(encoding="utf-8"))
    work = tmp_path / "checkout"
    work.mkdir()
    shutil.copytree(ROOT / "examples", work / "examples")
    (work / ".venv").symlink_to(ROOT / ".venv")
    skipped, left = [], []
    try:
        ran, make_checked = _run_all(blocks, work, left, skipped)
    finally:
        for pgid in left:                                    # the terminal closes: its background jobs end
            try:
                os.killpg(pgid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    with capsys.disabled():
        print(f"\nREADME: {ran} blocks ran, {make_checked} make blocks checked with make -n, "
              f"{len(skipped)} skipped for hardware" + "".join(f"\n  skipped {s}" for s in skipped))
    assert ran >= 3


def _run_all(blocks, work, left, skipped):
    ran, make_checked = 0, 0
    for line, code, marks in blocks:
        opts = " ".join(marks)
        if "hardware" in opts:
            skipped.append(f"README line {line}: {opts}")
            continue
        if _make_only(code):
            for c in _commands(code):
                target = c.split()[1]
                r = subprocess.run(["make", "-n", target], cwd=ROOT, capture_output=True, text=True, timeout=60)
                assert r.returncode == 0, f"README line {line}: make has no target {target!r}: {r.stderr}"
            make_checked += 1
            continue
        stand_in = None
        if "blender" in opts:
            token = re.search(r"WALDO_TOKEN=(\S+)", code)
            assert token, f"README line {line}: a blender block names its token"
            stand_in = _StandInBlender(token.group(1))
        m = re.search(r"ctrl-c after (\d+(?:\.\d+)?) s", opts)
        try:
            ready = (lambda: sum(msg.get("type") == "values" for msg in stand_in.applied) > 10) if stand_in else None
            rc, out, err, interrupted = _run_block(code, work, left, float(m.group(1)) if m else None, ready=ready)
        finally:
            if stand_in:
                stand_in.stop()
        assert "Traceback" not in err, f"README line {line}:\n{code}\n{err[-3000:]}"
        if interrupted:                                     # Ctrl-C: a clean stop, not an error
            assert rc in (0, 130), f"README line {line}: exit {rc} on Ctrl-C\n{out[-2000:]}\n{err[-2000:]}"
        else:
            assert rc == 0, f"README line {line} failed (exit {rc}):\n{code}\n{out[-2000:]}\n{err[-2000:]}"
        if stand_in:                                        # Blender really got the poses
            assert sum(msg.get("type") == "values" for msg in stand_in.applied) > 10, stand_in.applied[:3]
        ran += 1
    return ran, make_checked


def _help(path):
    import contextlib
    import io
    from waldo.assist.cli import main
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.raises(SystemExit) as e:
        main([*path, "--help"])
    assert e.value.code == 0, path
    return buf.getvalue()


def _command_path(seg):
    path = []
    for tok in seg.split()[1:]:
        if not re.fullmatch(r"[a-z][a-z0-9-]*", tok):
            break
        path.append(tok)
    return path


FLAG = re.compile(r"(?<![\w-])--?[a-zA-Z][\w-]*")


def test_readme_command_table_names_real_commands_and_options():
    """Every ``waldo ...`` of the README's command table is a command, and every option it names is one
    of that command's (``--help``), so the table cannot drift from the commands."""
    rows = [ln for ln in README.read_text(encoding="utf-8").splitlines() if ln.startswith("| `waldo ")]
    assert len(rows) >= 12
    helps, checked = {}, 0

    def help_of(path):
        if tuple(path) not in helps:
            helps[tuple(path)] = _help(path)
        return helps[tuple(path)]
    for row in rows:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", row)[1:-1]]
        row_cmds, last = [], None
        for seg in re.findall(r"`([^`]+)`", cells[0]):
            if seg.startswith("waldo "):
                last = _command_path(seg)
            elif re.fullmatch(r"[a-z][a-z0-9-]*(\s.*)?", seg) and last:
                last = last[:-1] + [seg.split()[0]]                  # `waldo ev3 scan` / `ports` / ...
            row_cmds.append(last)
            for flag in FLAG.findall(seg):
                assert re.search(rf"(?<![\w-]){re.escape(flag)}\b", help_of(last)), (row[:60], last, flag)
                checked += 1
        union = "\n".join(help_of(p) for p in row_cmds)
        for cell in cells[1:]:
            for seg in re.findall(r"`([^`]+)`", cell):
                target = help_of(_command_path(seg)) if seg.startswith("waldo ") else union
                for flag in FLAG.findall(seg):
                    assert re.search(rf"(?<![\w-]){re.escape(flag)}\b", target), (row[:60], seg, flag)
                    checked += 1
    assert checked >= 40, checked
