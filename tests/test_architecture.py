"""The design card's dependency rules, checked on the source: dependencies
point inward, mapping/ uses numpy and scipy only, bpy appears only in blender/."""
import ast
import os
import sys

import pytest

ROOT = os.path.join(os.path.dirname(__file__), "..")
PACKAGES = ("mapping", "capture", "render", "blender", "assist")
ALLOWED = {          # project packages each may import (besides itself)
    "mapping": set(),
    "capture": {"mapping"},
    "render": {"mapping"},
    "blender": {"mapping"},
    "assist": {"mapping", "capture", "render", "blender"},
}
STDLIB = set(sys.stdlib_module_names)


def _top(name):
    """The design-card package (or third-party top-level name) a dotted import names."""
    parts = name.split(".")
    return parts[1] if parts[0] == "waldo" and len(parts) > 1 else parts[0]


def imports(path):
    tree = ast.parse(open(path, encoding="utf-8").read(), path)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield _top(a.name), node.lineno
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield _top(node.module), node.lineno


def bare_imports(path):
    """Imports of a Waldo package by its bare name (``mapping``), outside the ``waldo`` namespace."""
    tree = ast.parse(open(path, encoding="utf-8").read(), path)
    for node in ast.walk(tree):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module else []
        for n in names:
            if n.split(".")[0] in PACKAGES:
                yield n, node.lineno


def sources(pkg):
    for dirpath, _, files in os.walk(os.path.join(ROOT, pkg)):
        for f in files:
            if f.endswith(".py"):
                yield os.path.join(dirpath, f)


@pytest.mark.parametrize("pkg", PACKAGES)
def test_dependencies_point_inward(pkg):
    bad = []
    for path in sources(pkg):
        for mod, line in imports(path):
            if mod in PACKAGES and mod != pkg and mod not in ALLOWED[pkg]:
                bad.append(f"{os.path.relpath(path, ROOT)}:{line} imports {mod}")
    assert not bad, "\n".join(bad)


def test_mapping_uses_numpy_and_scipy_only():
    bad = [f"{os.path.relpath(p, ROOT)}:{ln} imports {m}" for p in sources("mapping") for m, ln in imports(p)
           if m not in STDLIB and m not in ("numpy", "scipy", "mapping")]
    assert not bad, "\n".join(bad)


def test_bpy_only_in_blender():
    bad = [f"{os.path.relpath(p, ROOT)}:{ln}" for pkg in PACKAGES if pkg != "blender"
           for p in sources(pkg) for m, ln in imports(p) if m in ("bpy", "bpy_extras", "mathutils", "addon_utils")]
    assert not bad, "\n".join(bad)


def test_every_import_is_under_the_waldo_namespace():
    """Issue 12 item 9: installed (or bundled in Blender) the packages are ``waldo.*``, so the
    sources, tests and benches import them by that name and never as a bare ``mapping`` or ``blender``."""
    bad = []
    for top in PACKAGES + ("tests", "bench", "tools"):
        for path in sources(top):
            bad += [f"{os.path.relpath(path, ROOT)}:{ln} imports {n}" for n, ln in bare_imports(path)]
    assert not bad, "\n".join(bad)
