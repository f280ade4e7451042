"""The assembly booklet: one self-contained HTML page (inline CSS, no scripts) with its step pictures beside it.

``write_booklet(plan, folder)`` renders every step (:mod:`render.instructions`)
into ``step_NN.png`` and the finished prop into ``prop.png``, and writes
``index.html`` (which names the pictures by relative paths, so the folder can
be moved or zipped), ``assembly.json`` (the ``waldo-assembly`` plan) and
``prop.json`` (its ``waldo-prop`` model, for ``waldo register``).  Existing
files are kept as ``.bak`` (``mapping.outfile``).
"""
from __future__ import annotations

import html
import json
import time
from pathlib import Path

from waldo.mapping.outfile import write_text_atomic

_CSS = """
body{font-family:system-ui,sans-serif;max-width:880px;margin:2em auto;color:#222;line-height:1.45}
h1{font-size:1.6em} h2{font-size:1.2em;margin-top:2em;border-top:1px solid #ddd;padding-top:1em}
table{border-collapse:collapse} td,th{border:1px solid #ccc;padding:.25em .6em;text-align:left}
img{max-width:100%;border:1px solid #ddd} .port{font-weight:bold;color:#b36b00} .note{color:#555}
"""


def image_name(index: int) -> str:
    return f"step_{index:02d}.png"


def booklet_html(plan: dict, images: dict, cover: str | None = "prop.png") -> str:
    """The booklet page; ``images`` maps step index -> picture file (relative to the page)."""
    e = html.escape
    title = f"Building the prop for {plan.get('armature') or 'the character'}: {plan['configuration']}"
    out = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">", f"<title>{e(title)}</title>",
           f"<style>{_CSS}</style></head><body>", f"<h1>{e(title)}</h1>"]
    if plan.get("phrase"):
        out.append(f"<p>Say <q>{e(plan['phrase'])}</q> to switch Waldo to this configuration.</p>")
    if cover:
        out.append(f"<p><img src=\"{e(cover)}\" alt=\"the finished prop\"></p>")
    out.append("<h2>Ports</h2><table><tr><th>port</th><th>device</th><th>element</th><th>drives</th></tr>")
    drives = {s["element"]: "; ".join(d["text"] for d in s["drives"]) or (s.get("command") or "").replace("_", " ")
              for s in plan["steps"] if s.get("element")}
    for p, v in plan["ports"].items():
        if v:
            out.append(f"<tr><td class=\"port\">{e(p)}</td><td>{e(v['device'])}</td><td>{e(v['element'])}</td>"
                       f"<td>{e(drives.get(v['element'], '') or 'nothing (spare)')}</td></tr>")
    out.append("</table>")
    for n in plan.get("notes", []):
        out.append(f"<p class=\"note\">Note: {e(n)}.</p>")
    for s in plan["steps"]:
        port = f" &rarr; <span class=\"port\">port {e(s['port'])}</span>" if s.get("port") else ""
        out.append(f"<h2>Step {s['index']}: {e(s['device'])} {e(s.get('element') or s.get('brick') or '')}{port}</h2>")
        if s["index"] in images:
            out.append(f"<p><img src=\"{e(images[s['index']])}\" alt=\"step {s['index']}\"></p>")
        out.append(f"<p>{e(s['text'])}</p>")
        filled = ", ".join(f"{p}: {v['element']}" for p, v in s["inventory"].items() if v)
        out.append(f"<p class=\"note\">The brick's ports now: {e(filled or 'none')}.</p>")
    out.append("<p class=\"note\">Check the build with <code>waldo assemble RIGMAP --check</code>.</p>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def write_booklet(plan: dict, folder, width=640, height=480) -> dict:
    """Render and write the whole booklet into ``folder``; returns {"files": [...], "ms_per_image": float}."""
    from waldo.render.instructions import InstructionRenderer
    from waldo.render.output import write_png
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    images, files = {}, []
    with InstructionRenderer(plan, width, height) as r:
        t0 = time.perf_counter()
        for s in plan["steps"]:
            name = image_name(s["index"])
            write_png(out / name, r.step_image(s["index"]))
            images[s["index"]] = name
            files.append(name)
        dt = (time.perf_counter() - t0) / max(1, len(plan["steps"]))
        write_png(out / "prop.png", r.cover_image())
    files.append("prop.png")
    for name, text in (("index.html", booklet_html(plan, images)),
                       ("assembly.json", json.dumps(plan, indent=1) + "\n"),
                       ("prop.json", json.dumps(plan["prop"], indent=1) + "\n")):
        write_text_atomic(out / name, text)
        files.append(name)
    return {"files": files, "ms_per_image": 1000 * dt}
