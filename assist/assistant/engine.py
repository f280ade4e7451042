"""The assistant session: stages, verification, and one composited JPEG per camera frame.

Stages (docs/assistant.md):

* ``assembly`` - step k of the plan: the ghost of its part on the tracked parent, the port to plug; the
  step verifies when the brick reports the port (:func:`assist.assembly.verify.check_ports`) and the
  tags show the brick in place (:func:`assist.assembly.verify.check_pose`) for :attr:`confirm_frames`
  frames in a row; then a tick, and :attr:`advance_s` later the next step (after the last: alignment);
* ``alignment`` - the character's bones over the prop (the plan's bone points on the tracked bricks),
  coloured by the residual of the motor that carries them, and per motor an arrow and the degrees to turn
  it to the rest pose; ``register`` once all are within :attr:`tol_deg` takes the readings as the rest;
* ``posing`` - the bones on the prop as it is now, the readings as gauges, the active configuration,
  the link to Blender, the hip from the depth camera.

Without a camera, each stage shows the side-by-side view (the booklet's picture of the prop beside the
readings).  Actions come from the page, the touch sensor and the voice channel; all are executed in the
session thread, in order.
"""
from __future__ import annotations

import collections
import queue
import threading
import time

import cv2
import numpy as np

from waldo.assist.assembly.verify import check_pose, check_ports
from waldo.assist.registration.geometry import invert
from waldo.render.instructions import port_text

from . import compose, ghost, glthread
from .glthread import on_gl
from .tracking import Tracking
from .worker import Worker

STAGES = ("assembly", "alignment", "posing")
RANGES = {"deg": (-180.0, 180.0), "deg/s": (-360.0, 360.0), "m": (0.0, 2.55), "": (0.0, 1.0), "state": (0.0, 1.0)}
JPEG_QUALITY = 80
REGISTER_GRACE_S = 1.0


class Assistant(Worker):
    """One session.  ``camera``: a :class:`.devices.CameraFeed` or None; ``brick``: a :class:`.devices.BrickFeed`
    or None; ``tracker``: a :class:`capture.tags.PropTracker` for the plan's prop (needed with a camera);
    ``lib``: an LDraw :class:`render.ldraw.Library` for the ghost (None: the plan's box outline instead);
    ``publish(frame_id, jpeg, state)``: where frames go; ``link``: a :class:`.link.BlenderLink` or None;
    ``lego``: the LEGO design of the prop (:class:`assist.assembly.lego.LegoProp`) or None: with it and
    ``lib``, the ghost is the step's LEGO parts on the tracked link they go on (:class:`.ghost.LegoGhost`,
    a LEGO ``layout.json``), else the step's device part on the plan's parent, else the plan's box."""

    def __init__(self, plan, publish, camera=None, brick=None, tracker=None, lib=None, link=None, hip=None,
                 tol_deg=5.0, confirm_frames=3, advance_s=0.7, voice=None, lego=None):
        self.plan, self.publish = plan, publish
        self.camera, self.brick, self.tracker, self.lib, self.link, self.hip = camera, brick, tracker, lib, link, hip
        self.tol_deg, self.confirm_frames, self.advance_s = tol_deg, confirm_frames, advance_s
        self.voice = voice
        self.lego = ghost.LegoGhost(lego) if lego is not None and lib is not None else None
        self.stage, self.step = "assembly", 1
        self.verified_frames, self.verified_at = 0, None
        self.offsets = None
        self.frame_id = 0
        self.actions = queue.Queue()
        self.shown = {}                    # frame id -> page's display time (wall clock, s)
        self.sent = {}                     # frame id -> (capture wall time, sent wall time)
        self.stats = {"frames": 0, "compose_ms": 0.0, "cpu_s": 0.0}      # cpu_s: compositing's own CPU time
        self.message = None
        self.last_state = None
        self._booklet = {}
        self._subset_trackers = {}
        self._subset_lock = threading.Lock()
        self._renderer = None
        self._ghost_cache = {}
        self._memos = {}
        self._seen_seq = 0                 # the last tracking result the step checks counted
        self._alignment = None
        self._all_ok_at = -1e9
        self._ok_frames = collections.deque(maxlen=256)     # frame ids sent showing all motors at rest (the last few)
        Worker.__init__(self, "waldo-assist-session", join_s=3.0)
        self.motors = [s for s in plan["steps"] if s.get("joint") is not None and s.get("brick")]
        self.tracking = None
        if camera is not None:
            self.tracking = Tracking(camera, self._tracker, hip, want_hip=lambda: self.stage == "posing")

    # ------------------------------------------------------------ control
    def start(self):
        if self.tracking is not None:
            self.tracking.start()
        return Worker.start(self)

    def _stopped(self):
        if self.tracking is not None:
            self.tracking.stop()
        if self._renderer is not None:
            on_gl(self._renderer.close)

    def action(self, name, args=None):
        """Thread-safe: queue an action (from the page, touch or voice)."""
        if name == "shown":
            try:
                self.shown[int(args["frame"])] = float(args["t"])
            except (KeyError, TypeError, ValueError):
                pass
            if len(self.shown) > 4096:
                self.shown.pop(next(iter(self.shown)))
            return
        self.actions.put((name, dict(args or {})))

    def _do(self, name, args):
        n = len(self.plan["steps"])
        if name == "stage" and args.get("name") in STAGES:
            self.stage = args["name"]
        elif name == "next":
            if self.stage == "assembly" and self.step < n:
                self._goto(self.step + 1)
            elif self.stage == "assembly":
                self.stage = "alignment"
            elif self.stage == "alignment":
                self.stage = "posing"
        elif name == "back":
            if self.stage == "assembly" and self.step > 1:
                self._goto(self.step - 1)
            elif self.stage != "assembly":
                self.stage = STAGES[STAGES.index(self.stage) - 1]
        elif name == "register":
            self._register(force=bool(args.get("force")), frame=args.get("frame"))
        elif name == "keyframe" and self.link is not None:
            self.link.command("keyframe")
        elif name == "configuration" and self.link is not None:
            self.link.configuration(args.get("name"))

    def _goto(self, k):
        self.step, self.verified_frames, self.verified_at = k, 0, None

    def _register(self, force=False, frame=None):
        if self.stage != "alignment" and not force:
            self.message = "register in the rest-pose stage (2), once the arrows are gone"
            return
        # a motor seen in one tracking result and not the next must not refuse a press made while the page
        # offered register: all at rest within the last REGISTER_GRACE_S counts
        recent = time.perf_counter() - self._all_ok_at <= REGISTER_GRACE_S
        # and a press on a picture the session sent as all at rest (the page names it) is taken however late
        # it arrives: the page may show a frame half a second old on a busy machine
        recent = recent or (isinstance(frame, int) and frame in self._ok_frames)
        if self._alignment is not None and not self._alignment["all_ok"] and not recent and not force:
            self.message = f"not yet: turn the motors until every one is within {self.tol_deg:g}° (the arrows)"
            return
        values = {}
        if self.brick is not None:
            _c, _f, _inv, vals, _p = self.brick.snapshot()
            values = {m["element"]: vals.get(m["element"]) for m in self.motors
                      if isinstance(vals.get(m["element"]), (int, float))}
        self.offsets = values
        if self.link is not None and values:
            self.link.register(values)
        self.message = "registered: this is the rest pose" + ("" if values else " (no brick readings)")
        self.stage = "posing"

    # ------------------------------------------------------------ loop
    def _run(self):
        seen = 0
        last_state = 0.0
        while not self._stop.is_set():
            got = self.camera.wait(seen, 0.1) if self.camera is not None else None
            if self.camera is None:
                self._stop.wait(0.1)
            while True:
                try:
                    self._do(*self.actions.get_nowait())
                except queue.Empty:
                    break
            if self.voice is not None:
                for u in self.voice.drain():
                    self.obey(u.command)
            brick = self.brick.snapshot() if self.brick is not None else (False, None, None, {}, [])
            for press in brick[4]:
                self._press(press)
            if self.link is not None and brick[0]:
                self.link.values(brick[3])
            if got is not None:
                seen = self.camera.frames
                self._frame(got, brick)
                last_state = time.perf_counter()
            elif self.camera is None:
                self._side_by_side(brick)
            elif time.perf_counter() - last_state > 0.2:      # no frame: still tell the page what is wrong
                self.publish(None, None, self._state(brick, {}, time.time()))
                last_state = time.perf_counter()

    def obey(self, command):
        """A voice command (:class:`assist.speech.grammar.Command`): "next frame" / "previous frame" step the
        assembly (the grammar has no "next step"), "register", configuration phrases, "insert keyframe"."""
        name, args = command.name, dict(command.args)
        if name == "step_frame" and self.stage != "posing":
            self.action("next" if args.get("n", 1) > 0 else "back")
        elif name == "register":
            self.action("register")
        elif name == "configuration":
            self.action("configuration", {"name": args["name"]})
        elif self.link is not None:
            self.link.command(name, **args)

    def _press(self, element):
        if self.stage == "assembly":
            self.action("next")
        elif self.stage == "alignment":
            self.action("register")
        elif self.link is not None:
            self.link.press(element)

    # ------------------------------------------------------------ one frame
    def _frame(self, got, brick):
        """Composite one camera frame with the newest tracking result (:mod:`.tracking`) and send it."""
        _t_perf, t_wall, frame = got
        t0, c0, g0 = time.perf_counter(), time.thread_time(), glthread.cpu_s()
        K = frame.intrinsics.matrix()
        res = self.tracking.latest() if self.tracking is not None else None
        dets, poses = (res.dets, res.poses) if res is not None else ([], {})
        # the step checks count each tracking result once, and only the current tracker's
        fresh = res is not None and res.seq != self._seen_seq and res.tracker is self._tracker()
        if fresh:
            self._seen_seq = res.seq
        img = compose.tags(frame.color, dets)
        extra = {}
        if self.stage == "assembly":
            img, extra = self._assembly(img, K, poses, brick, fresh)
        elif self.stage == "alignment":
            img, extra = self._align(img, K, poses)
        else:
            img, extra = self._posing(img, K, poses, res)
        extra["tags"] = sorted(int(d.id) for d in dets)
        if res is not None:
            extra["tracking"] = {"seq": res.seq, "hz": round(self.tracking.rate_hz(), 1), "ms": round(res.ms, 1),
                                 "age_ms": round(1000 * (t_wall - res.t_wall), 1),
                                 "passes": list(res.passes)}
            if res.error:
                self.message = res.error
        self._send(img, t_wall, brick, extra, t0)
        self.stats["cpu_s"] += time.thread_time() - c0 + glthread.cpu_s() - g0

    def _tracker(self):
        """In the assembly stage, a tracker of the bricks built so far and the step's own: a brick not built
        yet is not searched for in every frame (the whole-frame search that a missing brick costs)."""
        if self.tracker is None or self.stage != "assembly":
            return self.tracker
        done = self.plan["steps"][:self.step]
        ids = {s.get("brick") for s in done} | (self.lego.built(done) if self.lego is not None else set())
        ids = frozenset(b for b in ids if b in self.tracker.layout)
        with self._subset_lock:                 # asked by the session and the tracking thread
            t = self._subset_trackers.get(ids)
            if t is None:
                from waldo.capture.tags import PropTracker
                # depth refines the rotation too, as `waldo assemble --check` tracks: the ghost stands on the
                # parent's pose, and a degree of its rotation is pixels at the far end of the part
                t = self._subset_trackers[ids] = PropTracker({b: self.tracker.layout[b] for b in ids},
                                                             fuse_depth="rotate")
        return t

    def _send(self, img, t_wall, brick, extra, t0):
        ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        self.frame_id += 1
        fid = self.frame_id
        state = self._state(brick, extra, t_wall)
        state["frame"] = fid
        if self.stage == "alignment" and extra.get("all_ok"):
            self._ok_frames.append(fid)
        self.publish(fid, jpg.tobytes(), state)
        self.sent[fid] = (t_wall, time.time())
        if len(self.sent) > 4096:
            self.sent.pop(next(iter(self.sent)))
        self.stats["frames"] += 1
        self.stats["compose_ms"] = 1000 * (time.perf_counter() - t0)

    def _ports_ok(self, inventory):
        if inventory is None:
            return None
        rep = check_ports(self.plan, inventory, upto=self.step)
        cur = rep.steps[self.step - 1]
        return cur.ok, cur.problems + rep.problems

    def _memo(self, name, key, fn):
        """``fn()``, computed again only when ``key`` (compared by identity, item by item) changes: the
        checks depend on the tracking result and the inventory, not on the frame they are drawn on."""
        old = self._memos.get(name)
        if old is None or len(old[0]) != len(key) or any(a is not b for a, b in zip(old[0], key)):
            old = self._memos[name] = (key, fn())
        return old[1]

    def _assembly(self, img, K, poses, brick, fresh=True):
        step = self.plan["steps"][self.step - 1]
        n = len(self.plan["steps"])
        connected, _fault, inventory, _v, _p = brick
        ports = self._memo("ports", (inventory, self.step), lambda: self._ports_ok(inventory)) if connected else None
        problems = []
        parent_T = poses.get(step["parent"]) if step.get("parent") else None
        lego = self.lego.placements(step, poses) if self.lego is not None else None
        drawn = None
        if lego:
            img, _m = compose.ghost(img, self.lib, lego, K, label=f"{port_text(step)}", cache=self._ghost_cache)
            drawn = {"kind": "lego", "on": self.lego.parent(step.get("element")), "parts": [p[0] for p in lego]}
        elif step.get("parent") and parent_T is not None:
            drawn = {"kind": "part" if self.lib is not None and ghost.part_of(step) else "box", "on": step["parent"]}
            if self.lib is not None and ghost.part_of(step):
                img, _m = compose.ghost(img, self.lib, ghost.placement(self.lib, step, parent_T), K,
                                        label=f"{port_text(step)}", cache=self._ghost_cache)
            else:
                from waldo.render.instructions import overlay_step
                img = overlay_step(img, K, parent_T, step)
        pose_ok = None
        if self.tracker is not None and self.lego is not None:
            # the LEGO prop: the link the step's block makes trackable, on the link it is pinned to
            lstep = self.lego.pose_step(step)
            if lstep is not None:
                pc = self._memo("pose", (poses, self.step), lambda: check_pose({"steps": [lstep]}, 1, poses))
                pose_ok = pc.status == "ok"
                problems += pc.problems
        elif self.tracker is not None and step.get("brick"):
            pc = self._memo("pose", (poses, self.step), lambda: check_pose(self.plan, self.step, poses))
            pose_ok = pc.status == "ok"
            problems += pc.problems
        if ports is not None:
            problems = ports[1] + problems
        checks = [c for c in (ports[0] if ports else None, pose_ok) if c is not None]
        ok = bool(checks) and all(checks)
        if fresh:                                  # frames in a row = tracking results in a row
            self.verified_frames = self.verified_frames + 1 if ok else 0
        if self.verified_frames >= self.confirm_frames and self.verified_at is None:
            self.verified_at = time.perf_counter()
        if self.verified_at is not None:
            compose.tick(img, f"step {self.step} done")
            if time.perf_counter() - self.verified_at >= self.advance_s:
                if self.step < n:
                    self._goto(self.step + 1)
                else:
                    self.stage = "alignment"
        on = self.lego.parent(step.get("element")) if self.lego is not None else None     # the LEGO link
        compose.banner(img, f"step {step['index']}/{n}: {step_label(step, on)}")
        return img, {"step": step["index"], "steps": n, "verified": self.verified_at is not None,
                     "text": step["text"], "problems": problems[:4],
                     "checks": {"ports": None if ports is None else ports[0], "pose": pose_ok}, "ghost": drawn}

    def _bones(self, img, K, poses, colour_of):
        drawn = []
        for b in self.plan["prop"]["bricks"]:
            T = poses.get(b["id"])
            if T is None:
                continue
            pts = {}
            for p in b.get("points", []):
                pts.setdefault(p["bone"], {})[p["at"]] = T[:3, :3] @ np.asarray(p["position"]) + T[:3, 3]
            for name, d in pts.items():
                if "head" in d and "tail" in d:
                    compose.bone(img, K, d["head"], d["tail"], colour_of(b["id"]), name)
                    drawn.append({"bone": name, "brick": b["id"], "head": d["head"].tolist(),
                                  "tail": d["tail"].tolist()})
        return drawn

    def _align(self, img, K, poses):
        motors, twist, arrows = self._memo("motors", (poses, self.tol_deg), lambda: self._motors(K, poses))
        bones = self._bones(img, K, poses,
                            lambda b: compose.residual_colour(twist.get(b, 0.0), self.tol_deg) if b in twist
                            else compose.WHITE)
        for P, label in arrows:                            # on top of the bones
            compose.arrow(img, K, P, label)
        seen = [m for m in motors if m["seen"]]          # a motor no tag shows cannot be checked: it is named
        all_ok = 2 * len(seen) >= len(motors) > 0 and all(m["ok"] for m in seen)
        self._alignment = {"all_ok": all_ok}
        if all_ok:
            self._all_ok_at = time.perf_counter()
        compose.banner(img, "rest pose: " + ("all motors at rest - register (r)" if all_ok else
                                              "turn each motor the way its arrow shows"),
                       compose.GREEN if all_ok else compose.WHITE)
        unseen = [m["element"] for m in motors if not m["seen"]]
        text = f"not seen (cannot check): {', '.join(unseen)}" if unseen else ""
        return img, {"motors": motors, "bones": bones, "all_ok": all_ok, "text": text}

    def _motors(self, K, poses):
        """Per motor: its state for the page, its twist from the rest pose (°) and its arrow (points, label)."""
        motors, twist, arrows = [], {}, []
        for s in self.motors:
            pc = check_pose(self.plan, s["index"], poses)
            if pc.twist_deg is None:
                motors.append({"element": s["element"], "port": s["port"], "brick": s["brick"], "seen": False,
                               "turn_deg": 0.0, "ok": False})
                continue
            T_cp, T_cb = poses[s["parent"]], poses[s["brick"]]
            T_plan = np.asarray(s["mount"]["T_parent_brick"], float)
            P, ang = compose.arc_points(T_cp, T_plan, invert(T_cp) @ T_cb, s["joint"]["axis"], s["joint"]["pivot"])
            ok = abs(ang) <= self.tol_deg
            twist[s["brick"]] = ang
            if not ok:
                arrows.append((P, f"{s['port']}: {abs(ang):.0f} deg"))
            motors.append({"element": s["element"], "port": s["port"], "brick": s["brick"], "seen": True,
                           "turn_deg": round(float(ang), 2), "ok": bool(ok),
                           "arrow_px": compose.project(K, P[[0, -1]]).round(2).tolist()})
        return motors, twist, arrows

    def _posing(self, img, K, poses, res):
        bones = self._bones(img, K, poses, lambda b: (80, 200, 255))
        extra = {"bones": bones}
        if self.hip is not None:
            extra["hip"] = res.hip if res is not None else None
        compose.banner(img, "posing" + (f": {self.link.config}" if self.link is not None and self.link.config else ""))
        return img, extra

    def _side_by_side(self, brick):
        t0 = time.perf_counter()
        k = self.step if self.stage == "assembly" else len(self.plan["steps"])
        pic = self._booklet.get(k)
        if pic is None:
            from waldo.render.instructions import InstructionRenderer
            if self._renderer is None:
                self._renderer = on_gl(InstructionRenderer, self.plan)
            pic = self._booklet[k] = on_gl(self._renderer.step_image, k)
        readings = self._readings(brick)
        step = self.plan["steps"][k - 1]
        lines = [f"step {k}/{len(self.plan['steps'])}: {step_label(step)}"] if self.stage == "assembly" else []
        img = compose.side_by_side(pic, readings, f"{self.stage} (no camera)", lines)
        extra = {}
        if self.stage == "assembly":
            ports = self._ports_ok(brick[2]) if brick[0] else None
            ok = bool(ports and ports[0])
            self.verified_frames = self.verified_frames + 1 if ok else 0
            if self.verified_frames >= self.confirm_frames and self.verified_at is None:
                self.verified_at = time.perf_counter()
            if self.verified_at is not None and time.perf_counter() - self.verified_at >= self.advance_s:
                self._goto(self.step + 1) if self.step < len(self.plan["steps"]) else setattr(self, "stage", "alignment")
            extra = {"step": k, "steps": len(self.plan["steps"]), "text": step["text"],
                     "verified": self.verified_at is not None, "problems": ports[1][:4] if ports else []}
        self._send(img, time.time(), brick, extra, t0)

    # ------------------------------------------------------------ state
    def _readings(self, brick):
        _c, _f, inventory, values, _p = brick
        els = self.brick.elements if self.brick is not None else []
        out = []
        for e in els:
            lo, hi = RANGES.get(e.unit, (-180.0, 180.0))
            v = values.get(e.id)
            off = (self.offsets or {}).get(e.id, 0.0) if e.unit == "deg" else 0.0
            out.append({"id": e.id, "port": e.port, "unit": e.unit, "lo": lo, "hi": hi,
                        "value": None if v is None else float(v) - off})
        return out

    def _state(self, brick, extra, t_wall):
        connected, bfault, _inv, _vals, _p = brick
        faults = []
        if self.camera is not None and self.camera.fault:
            faults.append(self.camera.fault)
        if self.brick is not None and bfault:
            faults.append(bfault)
        if self.link is not None and self.link.fault:
            faults.append(self.link.fault)
        devices = {"camera": "none (side by side)" if self.camera is None else
                   ("ok" if not self.camera.fault else "gone"),
                   "brick": "none" if self.brick is None else ("connected" if connected else "gone"),
                   "Blender": "not linked" if self.link is None else self.link.state}
        if self.brick is not None and self.brick.take_status():
            devices["take"] = self.brick.take_status()
        title = {"assembly": f"Assembly: step {self.step} of {len(self.plan['steps'])}",
                 "alignment": "Rest pose", "posing": "Posing"}[self.stage]
        st = {"stage": self.stage, "title": title, "text": extra.get("text") or self.message or "",
              "t_capture": t_wall, "faults": faults, "devices": devices, "readings": self._readings(brick),
              "configuration": None if self.link is None else self.link.config, "registered": self.offsets,
              "compose_ms": round(self.stats["compose_ms"], 2), "message": self.message}
        st.update({k: v for k, v in extra.items() if k != "text"})
        if extra.get("problems"):
            st["text"] = (st["text"] + " - " if st["text"] else "") + "; ".join(extra["problems"])
        self.last_state = st
        return st


def step_label(step, on=None) -> str:
    """The step in a line (e.g. ``medium motor medium1 on box1 into port D``); ``on``: what it goes on, when
    not the plan step's parent (the LEGO prop's link)."""
    what = step.get("element") or step.get("brick")
    port = f" into port {step['port']}" if step.get("port") else ""
    on = on or step.get("parent")
    on = f" on {on}" if on else ""
    return f"{step.get('device') or step.get('type')} {what}{on}{port}"
