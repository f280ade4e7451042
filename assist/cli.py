"""The ``waldo`` command.

Each sub-command lives in ``assist/commands/<name>.py`` and exposes
``register(subparsers)``, which adds its parser(s) and sets ``func(args) -> int``
on them.  Errors the user can fix (:data:`assist.errors.USER_ERRORS`) are
printed as one ``waldo: ...`` line on stderr with exit code 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from .errors import USER_ERRORS

COMMAND_MODULES = (
    "assist.commands.map",
    "assist.commands.blender",
    "assist.commands.ev3",
    "assist.commands.camera",
    "assist.commands.render",
    "assist.commands.register",
    "assist.commands.live",
    "assist.commands.indicators",
    "assist.commands.assemble",
    "assist.commands.listen",
    "assist.commands.body",
    "assist.commands.assist",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: one line, exit 2
        self.exit(2, f"waldo: {message} (see '{self.prog} --help')\n")


def build_parser():
    p = _Parser(prog="waldo", description="Waldo: pose Blender characters with a LEGO EV3 prop and your body.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for modname in COMMAND_MODULES:
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as e:
            if e.name == modname:      # that command is not part of this build
                continue
            raise
        mod.register(sub)
    return p


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except USER_ERRORS as e:
        print(f"waldo: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("waldo: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
