"""The Waldo tab of the 3D view's sidebar."""
import os

import bpy

from waldo.blender.livelink import follow

from .state import STATE


class VIEW3D_PT_waldo(bpy.types.Panel):
    bl_label = "Waldo"
    bl_idname = "VIEW3D_PT_waldo"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Waldo"

    def draw(self, context):
        lay = self.layout
        rm, poser = STATE["rigmap"], STATE["poser"]
        lay.operator("waldo.load_rigmap", icon="FILE_FOLDER")
        if rm is not None and poser is not None:
            box = lay.box()
            box.label(text=f"Rig map: {os.path.basename(STATE['path'])} ({poser.obj.name})")
            for c in rm.configurations:
                row = box.row()
                active = c.name == poser.config.name
                op = row.operator("waldo.set_configuration", text=c.name, depress=active,
                                  icon="RADIOBUT_ON" if active else "RADIOBUT_OFF")
                op.name = c.name
            col = box.column(align=True)
            for b in poser.config.bindings:
                col.label(text=f"{b.element} → {b.bone} {b.channel} {b.axis}"
                               f"{'' if b.sign > 0 else ' (−)'}")
            lay.operator("waldo.register_rest", icon="ARMATURE_DATA")
        col = lay.column(align=True)
        row = col.row(align=True)
        row.operator("waldo.keyframe", text="Key", icon="KEY_HLT").what = "both"
        row.operator("waldo.keyframe", text="Rot").what = "rotation"
        row.operator("waldo.keyframe", text="Loc").what = "location"
        row = col.row(align=True)
        row.operator("waldo.delete_keys", text="Delete Key", icon="KEY_DEHLT").everything = False
        row.operator("waldo.delete_keys", text="Delete All").everything = True
        row = col.row(align=True)
        row.operator("waldo.step_frame", text="", icon="REW").to = "first"
        row.operator("waldo.step_frame", text="-10").n = -10
        row.operator("waldo.step_frame", text="+10").n = 10
        row.operator("waldo.step_frame", text="", icon="FF").to = "last"
        row = col.row(align=True)
        row.operator("waldo.copy_pose", icon="COPYDOWN")
        row.operator("waldo.paste_pose", icon="PASTEDOWN").mirrored = False
        row.operator("waldo.paste_pose", text="Mirrored", icon="PASTEFLIPDOWN").mirrored = True
        rec = STATE["recorder"]
        lay.operator("waldo.record", text="Stop Recording" if rec is not None and rec.on else "Record",
                     icon="REC", depress=bool(rec is not None and rec.on))
        server = STATE["server"]
        box = lay.box()
        if server is None:
            box.operator("waldo.live_link", text="Start Live Link", icon="LINKED")
        else:
            host, port = server.address
            s = server.stats
            box.label(text=f"Listening on {host}:{port}, {server.clients} client(s)")
            box.label(text=f"applied {s['applied']}, dropped {s['dropped']}, refused {s['refused']}")
            if server.refusals:
                box.label(text=f"last refusal: {server.refusals[-1][2][:60]}", icon="ERROR")
            box.operator("waldo.live_link", text="Stop Live Link", icon="UNLINKED")
        _draw_follow(context, box)
        poser = STATE["poser"]
        if poser is not None and poser.values:
            col = box.column(align=True)
            for k, v in sorted(poser.values.items())[:8]:
                col.label(text=f"{k}: {v:.1f}" if isinstance(v, (int, float)) else f"{k}: -")
        proc = STATE.get("assistant")
        running = proc is not None and proc.poll() is None
        box = lay.box()
        box.operator("waldo.open_assistant", text="Close Assistant" if running else "Open Assistant",
                     icon="HIDE_OFF" if running else "WINDOW")
        for line in STATE.get("assistant_log") or []:
            box.label(text=line[:70])


def _draw_follow(context, box):
    """Prop follows timeline: on/off, speed, braking; the bones the prop cannot move."""
    settings = getattr(context.window_manager, "waldo_follow", None)
    if settings is None:
        return
    col = box.column(align=True)
    col.prop(settings, "follow")
    col.prop(settings, "speed")
    col.prop(settings, "hold")
    col.prop(settings, "hold_at_limits")
    col.operator("waldo.follow_now", icon="CON_ROTLIMIT")
    hand = follow.by_hand(STATE["poser"])
    if hand:
        col.label(text="Set by hand (the prop cannot move them):", icon="HAND")
        for bone, element in hand:
            col.label(text=f"  {bone} ({element})")
