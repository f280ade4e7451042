"""Build the Waldo Blender extension zip (no bpy needed).

The zip holds ``blender_manifest.toml`` and the ``*.py`` files of
``blender/addon/`` at its root, and under ``lib/`` the Waldo modules the add-on
imports, under the one ``waldo`` namespace (``lib/waldo/``) so that nothing
clashes with another add-on's modules: the ``waldo.blender`` package (minus the
add-on itself and the export scripts) and the ``waldo.mapping`` modules those
import (found from their import statements).
"""
from __future__ import annotations

import ast
import zipfile
from pathlib import Path

from waldo.mapping.outfile import check_output, install_file

ROOT = Path(__file__).resolve().parents[1]
_BLENDER_SKIP = {"addon", "export_rigify.py", "make_examples.py", "addon_build.py", "STATUS.txt"}


def _mapping_imports(path, in_mapping):
    """Names of the ``mapping`` modules that the file at ``path`` imports."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[:2] == ["waldo", "mapping"] and len(parts) > 2:
                    yield parts[2]
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0 and node.module and node.module.split(".")[:2] == ["waldo", "mapping"]:
                parts = node.module.split(".")
                yield from [parts[2]] if len(parts) > 2 else [a.name for a in node.names]
            elif node.level == 1 and in_mapping:
                yield from [node.module.split(".")[0]] if node.module else [a.name for a in node.names]


def mapping_modules(blender_files):
    """The ``mapping`` module files the given Blender-side files need, transitively (``__init__.py`` first).

    Blender bundles numpy but not scipy, so a needed module that imports scipy
    is an error here rather than a broken extension later.
    """
    need, todo = {"__init__"}, [(p, False) for p in blender_files]
    while todo:
        path, in_mapping = todo.pop()
        for name in _mapping_imports(path, in_mapping):
            if name not in need and (ROOT / "mapping" / f"{name}.py").exists():
                need.add(name)
                todo.append((ROOT / "mapping" / f"{name}.py", True))
    files = [ROOT / "mapping" / f"{n}.py" for n in sorted(need, key=lambda n: (n != "__init__", n))]
    for f in files:
        if "scipy" in {m.split(".")[0] for m in _top_imports(f)}:
            raise RuntimeError(f"the Blender extension would need {f.name}, which imports scipy (not in Blender)")
    return files


def _top_imports(path):
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module


def _files():
    addon = ROOT / "blender" / "addon"
    yield addon / "blender_manifest.toml", "blender_manifest.toml"
    yield ROOT / "LICENSE", "LICENSE"
    yield ROOT / "waldo" / "__init__.py", "lib/waldo/__init__.py"
    for p in sorted(addon.glob("*.py")):
        yield p, p.name
    blender_files = []
    for p in sorted((ROOT / "blender").rglob("*.py")):
        rel = p.relative_to(ROOT / "blender")
        if rel.parts[0] in _BLENDER_SKIP or "__pycache__" in rel.parts:
            continue
        blender_files.append(p)
        yield p, f"lib/waldo/blender/{rel.as_posix()}"
    for p in mapping_modules(blender_files + sorted(addon.glob("*.py"))):
        yield p, f"lib/waldo/mapping/{p.name}"


def build_zip(out):
    """Write the extension zip to ``out``; an existing file is kept as ``out.bak``.

    Returns ``(path, backup or None, number of files)``.
    """
    out = check_output(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    n = 0
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for src, arc in _files():
            z.write(src, arc)
            n += 1
    backup = install_file(tmp, out)            # byte-identical to the zip there: left alone, no backup
    return out, backup, n
