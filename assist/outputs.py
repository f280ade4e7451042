"""The pre-flight check of every output a command writes, and port-number options.

A command declares each output option with :func:`add_output` (instead of
``add_argument``); :func:`assist.cli.main` calls :func:`check_outputs` on the parsed
arguments before the command's function runs, so an output that cannot be
written (a folder where a file is meant, a read-only folder or file system, a
file where a folder is meant; :func:`mapping.outfile.check_output`) is one
``waldo: ...`` line and exit 2 before any work starts — never a traceback after
minutes of rendering or recording.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from waldo.mapping.outfile import check_output

KINDS = ("file", "folder", "new-file")   # new-file: read when it exists, written only when it does not (a log)


def add_output(parser, *flags, kind="file", **kw):
    """``parser.add_argument(*flags, **kw)`` for an output of ``kind``; returns the argparse action.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command's (leaf) parser.
    flags : str
        The option strings, e.g. ``"-o", "--output"``.
    kind : {"file", "folder", "new-file"}
        A file written (replaced with a backup), a folder written into, or a file
        written only when it does not exist yet.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, not {kind!r}")
    action = parser.add_argument(*flags, **kw)
    parser.set_defaults(_outputs=tuple(parser.get_default("_outputs") or ()) + ((action.dest, kind),))
    return action


def outputs_of(args) -> list[tuple[str, str, str]]:
    """``(option, path, kind)`` of each output given (or defaulted) in the parsed ``args``."""
    out = []
    for dest, kind in getattr(args, "_outputs", ()) or ():
        value = getattr(args, dest, None)
        if value:
            out.append((dest, str(value), kind))
    return out


def check_outputs(args) -> None:
    """Refuse an output of ``args`` that cannot be written (:class:`mapping.outfile.OutputNotWritable`,
    :class:`mapping.outfile.OutputIsAFolder`: one ``waldo:`` line, exit 2), before the command works."""
    for _dest, path, kind in outputs_of(args):
        if kind == "new-file":
            if Path(path).is_file():
                continue
            kind = "file"
        check_output(path, kind)


def port_number(text: str) -> int:
    """argparse ``type`` of a TCP/UDP port option: a whole number from 0 to 65535 (0: any free port)."""
    try:
        n = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number (a whole number from 0 to 65535)") from None
    if not 0 <= n <= 65535:
        raise argparse.ArgumentTypeError(f"{n} is not a port number (ports go from 0 to 65535)")
    return n
