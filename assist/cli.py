"""The ``waldo`` command.

Each sub-command lives in ``assist/commands/<name>.py`` and exposes
``register(subparsers)``, which adds its parser(s) and sets ``func(args) -> int``
on them; only the module of the command given is imported (start-up time), all of
them for ``--help``.  Errors the user can fix (:func:`assist.errors.user_errors`) are
printed as one ``waldo: ...`` line on stderr with exit code 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from .errors import user_errors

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


COMMANDS = {                # command name -> the module that registers it
    "map": "assist.commands.map", "blender": "assist.commands.blender", "blender-addon": "assist.commands.blender",
    "ev3": "assist.commands.ev3", "ev3-sim": "assist.commands.ev3", "camera": "assist.commands.camera",
    "render": "assist.commands.render", "register": "assist.commands.register", "live": "assist.commands.live",
    "indicators": "assist.commands.indicators", "assemble": "assist.commands.assemble",
    "listen": "assist.commands.listen", "body": "assist.commands.body", "assist": "assist.commands.assist",
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: one line, exit 2
        self.exit(2, f"waldo: {message} (see '{self.prog} --help')\n")


def _command_of(argv) -> str | None:
    """The command word of ``argv`` when it names a known command (no option before it), else None."""
    if argv and argv[0] in COMMANDS:
        return argv[0]
    return None


def build_parser(command: str | None = None):
    """The parser; with ``command``, only that command's module is imported and registered."""
    p = _Parser(prog="waldo", description="Waldo: pose Blender characters with a LEGO EV3 prop and your body.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    modules = (COMMANDS[command],) if command in COMMANDS else COMMAND_MODULES
    for modname in modules:
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as e:
            if e.name == modname:      # that command is not part of this build
                continue
            raise
        mod.register(sub)
    return p


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_of(argv))
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("waldo: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as e:
        if not isinstance(e, user_errors()):
            raise
        print(f"waldo: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
