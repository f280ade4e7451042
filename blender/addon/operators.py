"""The add-on's operators: rig map, configuration, registration, keys, timeline, recording, live link."""
import bpy
from bpy.props import BoolProperty, EnumProperty, IntProperty, StringProperty

from waldo.blender import keyframes as kf
from waldo.blender.livelink import apply as live
from waldo.blender.posing import Poser
from waldo.blender.recording import Recorder
from waldo.blender.rigmap import load_rigmap
from waldo.mapping.errors import MappingError

from .state import STATE


def _prefs(context):
    addon = context.preferences.addons.get(__package__)
    return addon.preferences if addon else None


def _armature(context):
    obj = context.active_object
    if obj is not None and obj.type == "ARMATURE":
        return obj
    rm = STATE["rigmap"]
    obj = bpy.data.objects.get(rm.armature) if rm else None
    return obj if obj is not None and obj.type == "ARMATURE" else None


def _config_items(self, context):
    rm = STATE["rigmap"]
    return [(c.name, c.name, f"say '{c.phrase}'") for c in rm.configurations] if rm else [("", "(no rig map)", "")]


class WALDO_OT_load_rigmap(bpy.types.Operator):
    """Load a Waldo rig map (waldo map -o rigmap.json) for the active armature"""
    bl_idname = "waldo.load_rigmap"
    bl_label = "Load Rig Map"
    filepath: StringProperty(subtype="FILE_PATH")
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        obj = None
        try:
            rm = load_rigmap(self.filepath)
            STATE["rigmap"] = rm
            obj = _armature(context)
            if obj is None:
                raise MappingError(f"select the armature to pose (the rig map names {rm.armature!r})")
            STATE["poser"] = Poser(obj, rm)
        except MappingError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        STATE["path"] = self.filepath
        self.report({"INFO"}, f"rig map with {len(rm.configurations)} configurations for {obj.name}")
        return {"FINISHED"}


class WALDO_OT_set_configuration(bpy.types.Operator):
    """Switch the active configuration"""
    bl_idname = "waldo.set_configuration"
    bl_label = "Set Configuration"
    name: EnumProperty(items=_config_items)

    def execute(self, context):
        if STATE["poser"] is None:
            self.report({"ERROR"}, "load a rig map first")
            return {"CANCELLED"}
        STATE["poser"].set_configuration(self.name)
        return {"FINISHED"}


class WALDO_OT_register_rest(bpy.types.Operator):
    """Take the latest element readings as the rest pose (registration)"""
    bl_idname = "waldo.register_rest"
    bl_label = "Register Rest Pose"

    def execute(self, context):
        poser = STATE["poser"]
        if poser is None:
            self.report({"ERROR"}, "load a rig map first")
            return {"CANCELLED"}
        poser.register(dict(poser.values))
        poser.rest()
        return {"FINISHED"}


def _bones():
    poser = STATE["poser"]
    return list(poser.bones) if poser is not None else None


class WALDO_OT_keyframe(bpy.types.Operator):
    """Insert a keyframe for the active configuration's bones"""
    bl_idname = "waldo.keyframe"
    bl_label = "Insert Keyframe"
    what: EnumProperty(items=[("both", "Location & Rotation", ""), ("rotation", "Rotation", ""),
                              ("location", "Location", "")], default="both")
    all_bones: BoolProperty(name="All Bones", default=False)

    def execute(self, context):
        obj = _armature(context)
        if obj is None:
            self.report({"ERROR"}, "select an armature")
            return {"CANCELLED"}
        n = kf.insert_keyframe(obj, what=self.what, bones=None if self.all_bones else _bones())
        self.report({"INFO"}, f"{n} channels keyed")
        return {"FINISHED"}


class WALDO_OT_delete_keys(bpy.types.Operator):
    """Delete the keys at the current frame (all keys with All)"""
    bl_idname = "waldo.delete_keys"
    bl_label = "Delete Keys"
    everything: BoolProperty(name="All Frames", default=False)

    def execute(self, context):
        obj = _armature(context)
        if obj is None:
            return {"CANCELLED"}
        if self.everything:
            kf.delete_all(obj)
        else:
            kf.delete_keys_at(obj, bones=_bones())
        return {"FINISHED"}


class WALDO_OT_step_frame(bpy.types.Operator):
    """Move in the timeline"""
    bl_idname = "waldo.step_frame"
    bl_label = "Step Frame"
    n: IntProperty(default=10)
    to: EnumProperty(items=[("step", "Step", ""), ("first", "First", ""), ("last", "Last", "")], default="step")

    def execute(self, context):
        {"step": lambda: kf.step_frame(self.n), "first": kf.first_frame, "last": kf.last_frame}[self.to]()
        return {"FINISHED"}


class WALDO_OT_copy_pose(bpy.types.Operator):
    """Copy the pose at the current frame"""
    bl_idname = "waldo.copy_pose"
    bl_label = "Copy Pose"

    def execute(self, context):
        obj = _armature(context)
        if obj is None:
            return {"CANCELLED"}
        STATE["clipboard"] = kf.copy_pose(obj)
        return {"FINISHED"}


class WALDO_OT_paste_pose(bpy.types.Operator):
    """Paste (optionally mirrored .L/.R) the copied pose at the current frame and key it"""
    bl_idname = "waldo.paste_pose"
    bl_label = "Paste Pose"
    mirrored: BoolProperty(name="Mirrored", default=False)

    def execute(self, context):
        obj = _armature(context)
        if obj is None or not STATE["clipboard"]:
            self.report({"ERROR"}, "copy a pose first")
            return {"CANCELLED"}
        kf.paste_pose(obj, STATE["clipboard"], mirrored=self.mirrored)
        return {"FINISHED"}


class WALDO_OT_record(bpy.types.Operator):
    """Start or stop continuous recording (one key per scene frame)"""
    bl_idname = "waldo.record"
    bl_label = "Record"

    def execute(self, context):
        server = STATE["server"]
        applier = server.apply if server is not None else None
        rec = applier.recorder if applier is not None else STATE["recorder"]
        if rec is not None and rec.on:
            rec.stop()
            return {"FINISHED"}
        obj = _armature(context)
        if obj is None:
            return {"CANCELLED"}
        rec = Recorder(obj, bones=_bones())
        rec.start()
        if applier is not None:
            applier.recorder = rec
        STATE["recorder"] = rec
        bpy.app.timers.register(_record_tick, first_interval=0.0)
        return {"FINISHED"}


def _record_tick():
    """Keys each new scene frame while recording, live link or not (main thread)."""
    rec = STATE["recorder"]
    if rec is None or not rec.on:
        return None
    try:
        rec.update()
    except ReferenceError:          # the armature was deleted
        rec.stop()
        return None
    return 0.5 / max(rec.fps, 1.0)


class WALDO_OT_live_link(bpy.types.Operator):
    """Start or stop the live link with the Waldo app"""
    bl_idname = "waldo.live_link"
    bl_label = "Live Link"

    def execute(self, context):
        if STATE["server"] is not None:
            live.stop(STATE["server"])
            STATE["server"] = None
            return {"FINISHED"}
        prefs = _prefs(context)
        obj = _armature(context)
        if obj is None or prefs is None or not prefs.token:
            self.report({"ERROR"}, "select an armature and set a token in the Waldo preferences")
            return {"CANCELLED"}
        try:
            STATE["server"] = live.start(obj, prefs.token, STATE["poser"], host=prefs.host, port=prefs.port)
        except OSError as e:
            self.report({"ERROR"}, f"cannot listen on {prefs.host}:{prefs.port}: {e.strerror or e}")
            return {"CANCELLED"}
        except ValueError as e:             # a token too short to resist guessing
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        return {"FINISHED"}


class WALDO_OT_open_assistant(bpy.types.Operator):
    """Open the assistant view (waldo assist) for the loaded rig map, linked to this Blender: no terminal"""
    bl_idname = "waldo.open_assistant"
    bl_label = "Open Assistant"

    def execute(self, context):
        import os
        import secrets
        import subprocess
        import threading
        proc = STATE.get("assistant")
        if proc is not None and proc.poll() is None:
            proc.terminate()
            STATE["assistant"] = None
            return {"FINISHED"}
        prefs = _prefs(context)
        if not STATE["path"] or prefs is None:
            self.report({"ERROR"}, "load a rig map first")
            return {"CANCELLED"}
        token = prefs.token or STATE.get("assistant_token") or secrets.token_urlsafe(16)
        if STATE["server"] is None:
            obj = _armature(context)
            if obj is None:
                self.report({"ERROR"}, "select the rig map's armature")
                return {"CANCELLED"}
            try:
                STATE["server"] = live.start(obj, token, STATE["poser"], host=prefs.host, port=prefs.port)
            except (OSError, ValueError) as e:
                self.report({"ERROR"}, f"cannot start the live link: {e}")
                return {"CANCELLED"}
            STATE["assistant_token"] = token
        else:
            token = STATE.get("assistant_token") or prefs.token
        host, port = STATE["server"].address
        cmd = [bpy.path.abspath(prefs.waldo_path) or "waldo", "assist", STATE["path"], "--blender", f"{host}:{port}"]
        if prefs.brick:
            cmd += ["--brick", prefs.brick]
        if prefs.camera:
            cmd += ["--camera", prefs.camera]
        env = dict(os.environ, WALDO_TOKEN=token)          # the child's environment only
        try:
            proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        except OSError as e:
            self.report({"ERROR"}, f"cannot run {cmd[0]!r} (set the waldo executable in the preferences): {e}")
            return {"CANCELLED"}
        STATE["assistant"], STATE["assistant_log"] = proc, []

        def read():
            for line in proc.stdout:
                STATE["assistant_log"] = (STATE["assistant_log"] + [line.rstrip()])[-5:]
        threading.Thread(target=read, daemon=True).start()
        return {"FINISHED"}


CLASSES = (WALDO_OT_load_rigmap, WALDO_OT_set_configuration, WALDO_OT_register_rest, WALDO_OT_keyframe,
           WALDO_OT_delete_keys, WALDO_OT_step_frame, WALDO_OT_copy_pose, WALDO_OT_paste_pose,
           WALDO_OT_record, WALDO_OT_live_link, WALDO_OT_open_assistant)
