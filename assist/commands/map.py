"""``waldo map``: map an armature onto the elements at hand."""
from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from pathlib import Path

from waldo.assist.outputs import add_output
from waldo.mapping.armature import filter_bones, load_armature
from waldo.mapping.elements import load_catalog, parse_elements
from waldo.mapping.errors import MappingError
from waldo.mapping.gains import parse_gains
from waldo.mapping.outfile import install_file, temporary_name, write_text_atomic
from waldo.mapping.progress import Progress
from waldo.mapping.options import MappingOptions, parse_weights
from waldo.mapping.configuration import rename
from waldo.mapping.phrases import NAMINGS, region
from waldo.mapping.rigmap import rigmap_to_dict
from waldo.mapping.solver import list_decompositions, solve

DEFAULT_ELEMENTS = "3xlarge,1xmedium,1xultrasonic,hip"


def register(sub):
    p = sub.add_parser("map", help="find the configurations that drive an armature with the elements at hand",
                       description="Find the cheapest configurations (partitions of the armature bound to the "
                                   "elements) through which every DOF can be controlled (Lamberti et al. 2018, §4).")
    p.add_argument("armature", help="armature JSON file (waldo-armature, see docs/formats.md)")
    p.add_argument("--elements", default=None,
                   help=f"elements at hand, e.g. '3xlarge,1xmedium,1xultrasonic,hip' (default: {DEFAULT_ELEMENTS}; "
                        "types: large, medium, gyro, ultrasonic, infrared, touch, hip)")
    p.add_argument("--mode", choices=("tui", "nui", "tui+nui"), default="tui+nui",
                   help="tangible only, body only (Kinect skeleton) or both (default)")
    p.add_argument("--po", action="store_true", help="P|O: drive orientation and position separately")
    p.add_argument("--no-symmetry", action="store_true", help="do not apply the .L/.R partitioning rules")
    p.add_argument("--weights", default="", help="metric weights, e.g. node=1,coverage=1,range=1,annoyance=1,"
                                                 "chain=1,symmetry=1,partitions=1")
    p.add_argument("--iterations", type=int, default=None, help="node-similarity iterations (default: 11, as the paper)")
    p.add_argument("--ns-scale", choices=("max", "l2"), default="max",
                   help="node-similarity scaling: best match = 1 as the paper (default), or l2 as the original code")
    p.add_argument("--paper-euler", action="store_true",
                   help="also bind 3-rotation bones as proper-Euler sequences (xyx...) as the paper does; they are "
                        "singular at the rest pose (default: the bone's own Euler order)")
    p.add_argument("--bones", nargs="+", metavar="PATTERN", help="map only these bones (names, globs, @listfile)")
    p.add_argument("--catalog", help="JSON file overriding element ranges/annoyance (layout of mapping/data/elements.json)")
    p.add_argument("--pin", action="append", default=[], metavar="ELEMENT=BONE:rot.x",
                   help="bind an element channel to a bone DOF; the solver completes the rest (repeatable)")
    p.add_argument("--forbid", action="append", default=[], metavar="ELEMENT=BONE",
                   help="never drive BONE with ELEMENT (repeatable)")
    p.add_argument("--gain", action="append", default=[], metavar="ELEMENT=VALUE",
                   help="gain of an element's bindings in their unit (deg/deg, m/m, deg/m, m/deg: the table shows "
                        "it), or ELEMENT=gear:RADIUS_M for a motor turning a pinion on a rack (repeatable)")
    p.add_argument("--decompositions", action="store_true",
                   help="summarise the candidate decompositions and their costs (with --json: every one in full)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    add_output(p, "-o", "--output", help="write the rig map to this file (an existing file is kept as .bak)")
    add_output(p, "--png", metavar="FILE.png",
               help="draw the configurations (one labelled panel each, a legend, an arrow for the way each motor "
                    "turns its bone); more than 6: a contact sheet of all of them in FILE.png and the panels on "
                    "FILE-p01.png, FILE-p02.png, ...")
    p.add_argument("--explain", action="store_true",
                   help="with --png: also show each configuration's cost (how awkward it is to drive: the "
                        "solver's penalties, lower is easier) and say what it means in the legend")
    p.add_argument("--names", choices=NAMINGS, default="bones",
                   help="name configurations (and their voice phrases) after their root bone ('left upper "
                        "arm', default) or by body part ('left front paw pinky')")
    p.set_defaults(func=run)


def _parse_pins(pins, forbids, arm, elements):
    ids = {c.id for c in elements.channels} if elements else set()
    out_p, out_f = [], []
    for text in pins:
        try:
            cid, rest = text.split("=", 1)
            bone, dof = rest.rsplit(":", 1)
            kind, axis = dof.split(".", 1)
        except ValueError:
            raise MappingError(f"--pin {text!r}: write ELEMENT=BONE:rot.x or ELEMENT=BONE:loc.y") from None
        cid, bone, kind, axis = cid.strip(), bone.strip(), kind.strip(), axis.strip()
        if ids and cid not in ids:
            raise MappingError(f"--pin {text!r}: no element channel {cid!r} (have {', '.join(sorted(ids))})")
        if bone not in arm:
            raise MappingError(f"--pin {text!r}: no bone {bone!r}")
        if kind not in ("rot", "loc") or axis not in ("x", "y", "z") or axis not in getattr(arm[bone], kind):
            raise MappingError(f"--pin {text!r}: bone {bone!r} has no controllable {kind}.{axis}")
        out_p.append((cid, bone, kind, axis))
    for text in forbids:
        if "=" not in text:
            raise MappingError(f"--forbid {text!r}: write ELEMENT=BONE")
        cid, bone = (s.strip() for s in text.split("=", 1))
        if ids and cid not in ids:
            raise MappingError(f"--forbid {text!r}: no element channel {cid!r}")
        if bone not in arm:
            raise MappingError(f"--forbid {text!r}: no bone {bone!r}")
        out_f.append((cid, bone))
    return tuple(out_p), tuple(out_f)


def build(args):
    arm = load_armature(args.armature)
    if args.bones:
        arm = filter_bones(arm, args.bones)
    catalog = load_catalog(args.catalog)
    spec = args.elements if args.elements is not None else ("" if args.mode == "nui" else DEFAULT_ELEMENTS)
    elements = parse_elements(spec, args.mode, catalog, limit=max(1, arm.dof_count))
    pins, forbids = _parse_pins(args.pin, args.forbid, arm, elements if args.mode != "nui" else None)
    kw = {}
    if args.iterations is not None:
        if args.iterations < 1:
            raise MappingError("--iterations must be at least 1")
        kw["iterations"] = args.iterations
    ids = {c.id for c in elements.channels} if args.mode != "nui" else None
    gains = tuple(sorted(parse_gains(args.gain, ids).items()))
    opts = MappingOptions(mode=args.mode, po=args.po, symmetry=not args.no_symmetry,
                          weights=parse_weights(args.weights), pins=pins, forbids=forbids,
                          ns_scale=args.ns_scale, paper_euler=args.paper_euler, gains=gains, **kw)
    return arm, elements, opts


def write_output(path, data):
    """Write JSON atomically; an existing file is kept as ``<name>.bak``."""
    p = Path(path)
    if p.is_dir():
        raise MappingError(f"cannot write {path}: it is a directory")
    try:
        write_text_atomic(p, json.dumps(data, indent=1) + "\n")
    except OSError as e:
        raise MappingError(f"cannot write {path}: {e.strerror or e}") from None


def _write_png(path, arm, data, explain=False):
    """Draw the pictures and install each (a byte-identical one already there is left alone, another
    kept as a backup); returns the pages (:class:`waldo.render.configurations.Page`)."""
    from waldo.render.configurations import draw_configurations, page_count, write_page
    p = Path(path)
    if p.is_dir():
        raise MappingError(f"cannot write {path}: it is a directory")
    n_pages = page_count(len(data["configurations"]))
    with Progress(f"draw {arm.name}'s configurations", total=n_pages, unit="pages", quiet_under_s=1.0) as bar:
        pages = draw_configurations(arm, data, str(p), explain=explain, on_page=bar.update)
    for pg in pages:
        target = Path(pg.path)
        tmp = temporary_name(target)
        try:
            write_page(pg, tmp)
            install_file(tmp, target)                 # the same picture as the one there: no backup piles up
        except OSError as e:
            raise MappingError(f"cannot write {target}: {e.strerror or e}") from None
        finally:
            tmp.unlink(missing_ok=True)
    return pages


def _say_pictures(pages, n, out=None):
    out = out or sys.stdout
    if len(pages) == 1:
        print(f"picture of the configurations: {pages[0].path}", file=out)
    else:
        per = len(pages[1].configurations)
        print(f"pictures of the configurations: {pages[0].path} (all {n} on one contact sheet), "
              f"{pages[1].path} ... {pages[-1].path} ({len(pages) - 1} pages of {per} labelled panels)", file=out)
    left = [t for pg in pages for t in pg.left_out]
    if left:
        print(f"note: {len(left)} labels found no free place and were left out: {', '.join(left)} "
              "(the table above lists every binding)", file=out)


def _braces(parts):
    return "  ".join("{" + ", ".join(p) + "}" for p in parts)


def _wrapped(text, width=110, indent="        ", cont=None):
    """``text`` wrapped at spaces outside braces (a partition ``{a, b}`` never splits), lines indented."""
    words, depth, cur = [], 0, ""
    for ch in text:
        depth += (ch == "{") - (ch == "}")
        if ch == " " and depth == 0:
            words.append(cur)
            cur = ""
        else:
            cur += ch
    words.append(cur)
    lines, line = [], indent + words[0]
    for w in words[1:]:
        if w and len(line) + 1 + len(w) > width:
            lines.append(line.rstrip())
            line = (indent + "  " if cont is None else cont) + w
        else:
            line += " " + w
    return "\n".join(lines + [line.rstrip()])


def print_decompositions(arm, elements, opts, decs, out=None, show=12):
    """The candidate decompositions, summarised: the best in full (grouped by body region when it has
    many partitions), then each other one as what it changes in the best; ``show`` of them at most."""
    out = out or sys.stdout
    for ln in _header(arm, elements, opts):
        print(ln, file=out)
    n = len(decs)
    if not decs:
        print("no candidate decomposition", file=out)
        return
    ks = [d.k for d in decs]
    print(f"{n} candidate decomposition{'s' if n != 1 else ''}, best first (cost {decs[0].cost:.3f} to "
          f"{decs[-1].cost:.3f}, {min(ks)} to {max(ks)} partitions):", file=out)
    best = decs[0]
    head = f"   1. cost {best.cost:8.3f}  {best.k} partition{'s' if best.k != 1 else ''}"
    if best.k <= 12:
        print(f"{head}: {_braces(best.partitions)}", file=out)
    else:
        groups = {}
        for part in best.partitions:
            groups.setdefault(region(arm, part[0]), []).append(part)
        print(f"{head}, by body region:", file=out)
        for reg, parts in groups.items():
            print(_wrapped(f"{reg} ({len(parts)}): {_braces(parts)}"), file=out)
    mine = {frozenset(p) for p in best.partitions}
    for i, d in enumerate(decs[1:show], 2):
        theirs = {frozenset(p) for p in d.partitions}
        gone = [p for p in best.partitions if frozenset(p) not in theirs]
        new = [p for p in d.partitions if frozenset(p) not in mine]
        where = sorted({region(arm, p[0]) for p in gone + new})
        print(_wrapped(f"{i:>4}. cost {d.cost:8.3f} (+{d.cost - best.cost:.3f})  {d.k} partitions: as 1, but "
                       f"{_braces(new)} for {_braces(gone)}  [{', '.join(where)}]", indent="", cont=" " * 8), file=out)
    if n > show:
        print(f"  ... and {n - show} more (cost {decs[show].cost:.3f} to {decs[-1].cost:.3f}); --json lists every "
              "one in full", file=out)


def _header(arm, elements, opts):
    comps = [c for c in arm.components() if any(arm[b].dofs for b in c)]
    moving = [b for b in arm.bones if b.dofs]
    mode = {"tui": "TUI", "nui": "NUI", "tui+nui": "TUI+NUI"}[opts.mode]
    lines = [f"{arm.name}: {len(moving)} moving bones of {len(arm.bones)}, {arm.dof_count} DOFs, "
             f"{len(comps)} component(s)"]
    if opts.mode != "nui":
        lines.append(f"elements: {' '.join(c.id for c in elements.channels)} ({elements.n} channels"
                     + (f"; commands: {' '.join(e.id for e in elements.commands)}" if elements.commands else "") + ")")
    else:
        lines.append("elements: the Kinect v1 skeleton (20 joints)")
    lines.append(f"mode {mode}, {'P|O' if opts.po else 'P&O'}, symmetries {'considered' if opts.symmetry else 'ignored'}")
    return lines


def print_table(result, out=None):
    out = out or sys.stdout
    arm, opts = result.armature, result.options
    for ln in _header(arm, result.elements, opts):
        print(ln, file=out)
    n = len(result.configurations)
    print(f"{n} configuration{'s' if n != 1 else ''}, total cost {result.total_cost:.3f}", file=out)
    for i, c in enumerate(result.configurations, 1):
        print(file=out)
        terms = "  ".join(f"{k} {v:.3f}" for k, v in c.terms.items() if abs(v) > 5e-4)
        print(f'[{i}] say "{c.phrase}" -> {c.name}: {", ".join(c.bones)}', file=out)
        print(f"    cost {c.cost:.3f}  ({terms or 'all terms 0'})", file=out)
        we = max([len("element")] + [len(b.channel) for b in c.bindings]) + 2
        wb = max([len("bone")] + [len(b.bone) for b in c.bindings]) + 2
        print(f"    {'element':<{we}}{'bone':<{wb}}{'DOF':<8}{'slot':<7}{'cost':>7}  gain", file=out)
        for b in c.bindings:
            slot = "" if b.slot is None else f"{b.slot} {c.rotation_orders.get(b.bone, '')}"
            gain = f"{b.gain:.4g} {b.unit}" + ("" if b.unit in ("deg/deg", "m/m") else f"  ({b.gain_from})")
            print(f"    {b.channel:<{we}}{b.bone:<{wb}}{b.kind + ' ' + b.axis:<8}{slot:<7}{b.cost:>7.3f}  {gain}",
                  file=out)
    for note in result.notes:
        print(f"note: {note}", file=out)


@contextmanager
def _ticking(arm):
    """The elapsed time on stderr while a big rig is mapped (nothing for one that maps within a second)."""
    with Progress(f"map {arm.name} ({len(arm.bones)} bones)", quiet_under_s=1.0) as bar, bar.ticking():
        yield


def run(args):
    arm, elements, opts = build(args)
    if args.decompositions:
        with _ticking(arm):
            decs = list_decompositions(arm, elements, opts)
        if args.json:
            data = {"decompositions": [{"partitions": [list(p) for p in d.partitions], "partition_count": d.k,
                                        "cost": round(d.cost, 6), "partition_cost_sum": round(d.base, 6)}
                                       for d in decs]}
            print(json.dumps(data, indent=1))
        else:
            print_decompositions(arm, elements, opts, decs)
        return 0
    with _ticking(arm):
        result = solve(arm, elements, opts)
    rename(result.configurations, arm, args.names)
    data = rigmap_to_dict(result)
    if args.output:
        write_output(args.output, data)
    pages = _write_png(args.png, arm, data, args.explain) if args.png else None
    if args.json:
        print(json.dumps(data, indent=1))
    else:
        print_table(result)
        if args.output:
            print(f"\nrig map written to {args.output}")
        if pages:
            _say_pictures(pages, len(data["configurations"]))
    return 0
