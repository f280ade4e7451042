"""Waldo for Blender: the sidebar panel, its operators and the live link.

Packaged by ``waldo blender-addon -o waldo.zip`` as a Blender 4.2+ extension; the
Waldo modules it needs (``waldo.blender``, ``waldo.mapping``) travel in the
zip's ``lib`` folder, which this file puts on ``sys.path``: one ``waldo``
package there, so no other add-on's ``mapping`` or ``blender`` is shadowed.
"""
import os
import sys

_LIB = os.path.join(os.path.dirname(os.path.abspath(__file__)), "lib")
if os.path.isdir(_LIB) and _LIB not in sys.path:
    sys.path.insert(0, _LIB)

import bpy  # noqa: E402
from bpy.props import IntProperty, StringProperty  # noqa: E402

from waldo.blender.livelink import apply as live  # noqa: E402

from . import operators, panel  # noqa: E402
from .state import STATE  # noqa: E402


class WaldoPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    host: StringProperty(name="Address", default="127.0.0.1",
                         description="Address the live link listens on (keep 127.0.0.1 unless you need another)")
    port: IntProperty(name="Port", default=11000, min=1, max=65535)
    token: StringProperty(name="Token", subtype="PASSWORD", default="",
                          description="Shared secret the Waldo app must present")

    waldo_path: StringProperty(name="waldo executable", subtype="FILE_PATH", default="waldo",
                               description="The waldo command that 'Open Assistant' runs (e.g. .venv/bin/waldo)")
    brick: StringProperty(name="Brick", default="",
                          description="--brick for the assistant: usb, wifi, bt:MAC, sim (empty: none)")
    camera: StringProperty(name="Camera", default="",
                           description="--camera for the assistant: openni, a .oni file, a folder (empty: none)")

    def draw(self, context):
        col = self.layout.column()
        col.prop(self, "host")
        col.prop(self, "port")
        col.prop(self, "token")
        col.prop(self, "waldo_path")
        col.prop(self, "brick")
        col.prop(self, "camera")


CLASSES = (WaldoPreferences,) + operators.CLASSES + (panel.VIEW3D_PT_waldo,)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    if STATE["recorder"] is not None:
        STATE["recorder"].stop()
    if STATE["server"] is not None:
        live.stop(STATE["server"])
        STATE["server"] = None
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
