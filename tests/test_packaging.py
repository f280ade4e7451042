"""Packaging (issue 12 item 9): one ``waldo`` namespace in the wheel and in the Blender extension,
an SPDX licence string, and a manifest that points at Waldo rather than at the paper's repository."""
import os
import subprocess
import sys
import tomllib
import zipfile

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
FOLDERS = ("mapping", "capture", "render", "blender", "assist")


def _pyproject():
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        return tomllib.load(f)


def test_every_folder_is_packaged_under_waldo():
    st = _pyproject()["tool"]["setuptools"]
    assert st["package-dir"] == {"waldo": "waldo", **{f"waldo.{f}": f for f in FOLDERS}}
    want = {"waldo"}
    for top in FOLDERS:
        for d, ds, fs in os.walk(os.path.join(ROOT, top)):
            ds[:] = [x for x in ds if x != "__pycache__"]
            rel = os.path.relpath(d, ROOT).replace(os.sep, ".")
            if "__init__.py" in fs or any(not f.endswith(".py") for f in fs):
                want.add("waldo." + rel)
    assert set(st["packages"]) == want
    assert not any(p.split(".")[0] in FOLDERS for p in st["packages"])


def test_license_is_an_spdx_string():
    p = _pyproject()["project"]
    assert p["license"] == "MIT"            # PEP 639: the table form is deprecated by setuptools
    assert os.path.exists(os.path.join(ROOT, "LICENSE"))


def test_wheel_holds_only_the_waldo_namespace(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                        "-w", str(tmp_path), ROOT], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    (whl,) = tmp_path.glob("*.whl")
    names = zipfile.ZipFile(whl).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"waldo"}
    for must in ("waldo/mapping/data/elements.json", "waldo/assist/assistant/static/index.html",
                 "waldo/blender/addon/blender_manifest.toml", "waldo/assist/cli.py"):
        assert must in names
