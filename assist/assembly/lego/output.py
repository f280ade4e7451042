"""What ``waldo assemble -o DIR`` writes for the LEGO prop: ``prop.mpd``, ``parts.xml`` (a BrickLink
wanted list), ``lego.html`` (per block: the parts to take, the picture with the new parts highlighted
and the earlier ones faded) and ``lego_step_NN.png``.  Pictures are drawn from the LDraw library's real
part geometry (:mod:`render.ldraw`); without the library the model files are still written."""
from __future__ import annotations

import html
import time
from collections import Counter
from pathlib import Path
from xml.sax.saxutils import escape

from waldo.mapping.outfile import write_text_atomic

from . import parts as P
from .design import LegoProp, to_ldraw
from .mpd import write_mpd


def parts_list(prop: LegoProp, pieces=None) -> list[tuple[str, int, int]]:
    """``[(part, colour, count)]`` of ``pieces`` (default all), most numerous first."""
    idx = range(len(prop.pieces)) if pieces is None else pieces
    c = Counter((prop.pieces[i].part, prop.pieces[i].colour) for i in idx)
    return sorted(((p, col, n) for (p, col), n in c.items()), key=lambda x: (-x[2], x[0]))


def bricklink_xml(prop: LegoProp) -> str:
    """A BrickLink wanted list (``<INVENTORY><ITEM>...``, the format of BrickLink's 'Upload' page)."""
    out = ["<INVENTORY>"]
    for part, colour, n in parts_list(prop):
        out += ["  <ITEM>", "    <ITEMTYPE>P</ITEMTYPE>", f"    <ITEMID>{escape(P.BRICKLINK.get(part, part))}</ITEMID>",
                f"    <COLOR>{P.BRICKLINK_COLOUR.get(colour, 0)}</COLOR>", f"    <MINQTY>{n}</MINQTY>", "  </ITEM>"]
    out.append("</INVENTORY>")
    return "\n".join(out) + "\n"


def _placements(prop: LegoProp):
    return [(p.part, p.colour, to_ldraw(p.T)) for p in prop.pieces]


def render_steps(prop: LegoProp, width=640, height=480, lib=None):
    """``[(block, rgb)]``: per block the prop so far, the block's parts highlighted, earlier ones faded."""
    from waldo.render.ldraw import Library
    from waldo.render.ldraw.draw import fit_camera, render_placements
    lib = lib or Library()
    pl = _placements(prop)
    K, T = fit_camera(lib, pl, width, height)
    out, done = [], []
    for blk in prop.blocks:
        shown = done + list(blk.pieces)
        sub = [pl[i] for i in shown]
        new = set(range(len(done), len(shown)))
        img = render_placements(lib, sub, K, T, width, height, highlight=new, fade=set(range(len(done))))
        out.append((blk, img))
        done = shown
    return out


def _html(prop: LegoProp, name: str, pictures: dict, ports: dict | None = None) -> str:
    from .words import step_texts
    texts = step_texts(prop, ports)
    e = html.escape
    rows = "".join(f"<tr><td>{n}×</td><td>{e(P.NAMES.get(p, p))}</td><td>{e(p)}</td><td>{c}</td></tr>"
                   for p, c, n in parts_list(prop))
    out = ["<!doctype html><html><head><meta charset='utf-8'>", f"<title>{e(name)}: the LEGO prop</title>",
           "<style>body{font-family:sans-serif;max-width:60em;margin:auto}img{max-width:100%;border:1px solid #ccc}"
           "table{border-collapse:collapse}td{padding:2px 8px;border-bottom:1px solid #eee}"
           ".take{background:#fff7e0;padding:4px 8px}</style></head><body>",
           f"<h1>{e(name)}: the prop in LEGO parts</h1>",
           f"<p>{len(prop.pieces)} parts in {len(prop.blocks)} steps. Open <a href='prop.mpd'>prop.mpd</a> in "
           "LeoCAD, LDCad or Stud.io; order what you lack with <a href='parts.xml'>parts.xml</a> (BrickLink "
           "wanted list).</p>", "<h2>All parts</h2><table>", rows, "</table>"]
    for k, blk in enumerate(prop.blocks, 1):
        take = ", ".join(f"{n}× {e(P.NAMES.get(p, p))}" for p, c, n in parts_list(prop, blk.pieces))
        out += [f"<h2>Step {k}: {e(blk.title)}</h2>", f"<p class='take'>Take: {take}</p>", f"<p>{e(texts[k - 1])}</p>"]
        if k in pictures:
            out.append(f"<img src='{pictures[k]}' alt='step {k}'>")
    for n in prop.notes:
        out.append(f"<p>{e(n)}</p>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def _write_print_png(path: Path, page) -> None:
    """A grey page as PNG with its 300 dpi in the file (pHYs), so that it prints at true size."""
    from PIL import Image
    from waldo.mapping.outfile import install_file, temporary_name
    from .tagsheet import DPI
    tmp = temporary_name(path)
    Image.fromarray(page).save(tmp, format="PNG", dpi=(DPI, DPI))
    install_file(tmp, path)                       # the same sheet as the one there: no backup piles up


def write_lego(prop: LegoProp, folder, name="prop", pictures=True, ports=None, lib=None) -> dict:
    """Write the model files (and, with the LDraw library ``lib`` — default: found — the pictures) into
    ``folder``."""
    import json
    from waldo.render.output import write_png
    from .tags import TAG_M, brick_id, layout_document, prop_document
    from .tagsheet import tag_sheet
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    files = ["prop.mpd", "parts.xml", "lego.html", "layout.json", "prop_lego.json", "tags.png"]
    write_text_atomic(out / "prop.mpd", write_mpd(prop, name))
    write_text_atomic(out / "parts.xml", bricklink_xml(prop))
    from waldo.render.ldraw import Library, LDrawMissing
    note = None
    if lib is None:
        try:
            lib = Library()
        except LDrawMissing as e:
            note = str(e)
    write_text_atomic(out / "layout.json", json.dumps(layout_document(prop, prop.tags, lib)) + "\n")
    write_text_atomic(out / "prop_lego.json", json.dumps(prop_document(prop, name), indent=1) + "\n")
    labels = []
    for link, t in sorted(prop.tags.items(), key=lambda kv: kv[1]["id"]):
        lk = prop.links[link]
        what = f"on the panel of {brick_id(prop, link)}" + (f" ({', '.join(lk.bones)})" if lk.bones else "")
        labels.append((t["id"], what))
    _write_print_png(out / "tags.png", tag_sheet(labels, TAG_M, f"{name}: tags of the LEGO prop"))
    pics, ms = {}, None
    if pictures and lib is not None:
        from waldo.render.output import write_png
        t0 = time.perf_counter()
        steps = render_steps(prop, lib=lib)
        ms = 1000 * (time.perf_counter() - t0) / max(1, len(steps))
        for k, (_, img) in enumerate(steps, 1):
            pics[k] = f"lego_step_{k:02d}.png"
            write_png(out / pics[k], img)
            files.append(pics[k])
    write_text_atomic(out / "lego.html", _html(prop, name, pics, ports))
    return {"files": files, "ms_per_image": ms, "note": note}
