"""The add-on's operators: rig map, configuration, registration, keys, timeline, recording, live link."""
import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from waldo.blender import keyframes as kf
from waldo.blender.livelink import apply as live
from waldo.blender.livelink import follow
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


def _follow_settings_changed(self, context):
    f = STATE["follower"]
    if f is None:
        return
    limits_changed = f.hold_at_limits != self.hold_at_limits
    f.on, f.speed_deg_s, f.hold, f.hold_at_limits = self.follow, self.speed, self.hold, self.hold_at_limits
    if limits_changed:
        f.send_limits(force=True)


class WaldoFollowSettings(bpy.types.PropertyGroup):
    """The panel's "prop follows timeline" settings (window manager: not saved in .blend files)."""
    follow: BoolProperty(name="Prop Follows Timeline", default=True, update=_follow_settings_changed,
                         description="On a frame change, playback stop, paste or configuration switch, the "
                                     "prop's motors turn to the pose Blender shows")
    speed: FloatProperty(name="Speed", default=follow.DEFAULT_SPEED_DEG_S, min=20.0, max=1000.0, unit="NONE",
                         update=_follow_settings_changed, description="Motor speed, degrees per second")
    hold: BoolProperty(name="Keep Braked", default=False, update=_follow_settings_changed,
                       description="Keep the motors braked at the pose (else they are released for the hand)")
    hold_at_limits: BoolProperty(name="Hold at Limits", default=True, update=_follow_settings_changed,
                                 description="Brake a motor where its bone meets a Limit Rotation constraint")

    @classmethod
    def register(cls):
        bpy.types.WindowManager.waldo_follow = PointerProperty(type=cls)

    @classmethod
    def unregister(cls):
        if STATE["follower"] is not None:          # the add-on is disabled: no handler of ours stays behind
            STATE["follower"].uninstall()
            STATE["follower"] = None
        del bpy.types.WindowManager.waldo_follow


def _attach_follower(context):
    """Hook the prop-follows-timeline sender to the live link just started, with the panel's settings."""
    STATE["follower"] = f = follow.attach(STATE["server"])
    s = context.window_manager.waldo_follow
    f.on, f.speed_deg_s, f.hold, f.hold_at_limits = s.follow, s.speed, s.hold, s.hold_at_limits


def _stop_live_link():
    follow.detach(STATE["server"])
    live.stop(STATE["server"])
    STATE["server"] = STATE["follower"] = None


def _followed(reason):
    if STATE["follower"] is not None:
        STATE["follower"].send(reason)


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
        _followed("configuration")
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
        _followed("paste")
        return {"FINISHED"}


class WALDO_OT_follow_now(bpy.types.Operator):
    """Turn the prop's motors to the pose Blender shows now"""
    bl_idname = "waldo.follow_now"
    bl_label = "Send Pose to Prop"

    def execute(self, context):
        f = STATE["follower"]
        if f is None or not f.send("request"):
            self.report({"ERROR"}, "start the live link and 'waldo live' first")
            return {"CANCELLED"}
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
            _stop_live_link()
            return {"FINISHED"}
        prefs = _prefs(context)
        obj = _armature(context)
        if obj is None or prefs is None or not prefs.token:
            self.report({"ERROR"}, "select an armature and set a token in the Waldo preferences")
            return {"CANCELLED"}
        try:
            STATE["server"] = live.start(obj, prefs.token, STATE["poser"], host=prefs.host, port=prefs.port)
            _attach_follower(context)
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
                _attach_follower(context)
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


CLASSES = (WaldoFollowSettings, WALDO_OT_load_rigmap, WALDO_OT_set_configuration, WALDO_OT_register_rest,
           WALDO_OT_keyframe, WALDO_OT_delete_keys, WALDO_OT_step_frame, WALDO_OT_copy_pose, WALDO_OT_paste_pose,
           WALDO_OT_follow_now, WALDO_OT_record, WALDO_OT_live_link, WALDO_OT_open_assistant)
