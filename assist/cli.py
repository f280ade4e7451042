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
from .outputs import check_outputs

COMMAND_MODULES = (
    "waldo.assist.commands.map",
    "waldo.assist.commands.blender",
    "waldo.assist.commands.ev3",
    "waldo.assist.commands.camera",
    "waldo.assist.commands.render",
    "waldo.assist.commands.register",
    "waldo.assist.commands.live",
    "waldo.assist.commands.indicators",
    "waldo.assist.commands.assemble",
    "waldo.assist.commands.listen",
    "waldo.assist.commands.body",
    "waldo.assist.commands.assist",
)


COMMANDS = {                # command name -> the module that registers it
    "map": "waldo.assist.commands.map", "blender": "waldo.assist.commands.blender", "blender-addon": "waldo.assist.commands.blender",
    "ev3": "waldo.assist.commands.ev3", "ev3-sim": "waldo.assist.commands.ev3", "camera": "waldo.assist.commands.camera",
    "render": "waldo.assist.commands.render", "register": "waldo.assist.commands.register", "live": "waldo.assist.commands.live",
    "indicators": "waldo.assist.commands.indicators", "assemble": "waldo.assist.commands.assemble",
    "listen": "waldo.assist.commands.listen", "body": "waldo.assist.commands.body", "assist": "waldo.assist.commands.assist",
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
        check_outputs(args)                # every output, before any work (assist/outputs.py)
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
