"""Waldo: pose and animate Blender characters with a LEGO EV3 prop and your body.

Every Waldo module lives under this one namespace (``waldo.mapping``,
``waldo.capture``, ``waldo.render``, ``waldo.blender``, ``waldo.assist``), so
nothing Waldo installs can clash with another distribution or with a Blender
add-on's ``mapping`` or ``blender`` module.

In a source checkout the design card's folders sit at the repository's top
level, beside this package, and are found from here; installed (a wheel, or
the Blender extension's ``lib``) they are this package's own sub-folders.
"""
import os as _os

PACKAGES = ("mapping", "capture", "render", "blender", "assist")

_here = _os.path.dirname(_os.path.abspath(__file__))
if not _os.path.isdir(_os.path.join(_here, "mapping")):
    _root = _os.path.dirname(_here)
    if _os.path.isdir(_os.path.join(_root, "mapping")) and _root not in __path__:
        __path__.append(_root)
