"""Live posing: EV3 samples to a running Blender through the live link.

A :class:`LiveSession` sits between a :class:`capture.ev3.stream.Poller` and a
:class:`blender.livelink.client.LiveLinkClient`.  Blender holds the same rig map
(loaded in the Waldo panel) and maps the readings to bones itself
(``values`` frames, docs/protocol.md), so what crosses the link is the raw
readings of the elements the rig map binds, in element units (degrees,
metres).  Touch-sensor presses run the command the active configuration names
for them in its ``commands`` (the paper's keyframe button by default).

The session never imports bpy; it is plain data in, messages out, so it is
tested against the real Blender-side server in the bpy module.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

#: rig-map command name -> (live-link command, args); ``next_configuration`` is handled here.
TOUCH_COMMANDS = {
    "insert_keyframe": ("keyframe", {}),
    "delete_keys": ("delete_keys", {}),
    "next_frame": ("step_frame", {"n": 1}),
    "previous_frame": ("step_frame", {"n": -1}),
    "first_frame": ("first_frame", {}),
    "last_frame": ("last_frame", {}),
    "copy_pose": ("copy_pose", {}),
    "paste_pose": ("paste_pose", {}),
    "paste_pose_mirrored": ("paste_pose", {"mirrored": True}),
    "toggle_record": ("record", None),
    "next_configuration": ("configuration", None),
}


class SessionError(ValueError):
    """The rig map and the connected elements cannot work together (one readable sentence)."""


@dataclass
class SessionStats:
    frames: int = 0            # values frames sent
    stale: int = 0             # samples not sent because they were stale
    presses: int = 0           # touch presses seen
    commands: int = 0          # commands sent
    voice: int = 0             # of which voice commands
    refused: list = field(default_factory=list)   # reasons the server gave

    def as_dict(self):
        return {"frames": self.frames, "stale": self.stale, "presses": self.presses,
                "commands": self.commands, "voice": self.voice, "refused": list(self.refused)}


def _configurations(rigmap_doc):
    return [c for c in rigmap_doc["configurations"]]


def bound_elements(rigmap_doc):
    """Element ids that some binding of the rig map reads (``hip.x`` style ids for hip channels)."""
    return sorted({b["element"] for c in _configurations(rigmap_doc) for b in c["bindings"]})


def plan_elements(rigmap_doc, stream_ids):
    """Which bound elements the stream gives, and which it lacks.

    Parameters
    ----------
    rigmap_doc : dict
        A validated ``waldo-rigmap`` document.
    stream_ids : iterable of str
        Element ids the brick streams (``large1``, ``touch1``, ...).

    Returns
    -------
    (list, list)
        Bound ids present in the stream, bound ids missing from it.

    Raises
    ------
    SessionError
        When no bound element is in the stream at all.
    """
    stream_ids = set(stream_ids)
    bound = bound_elements(rigmap_doc)
    have = [e for e in bound if e in stream_ids]
    missing = [e for e in bound if e not in stream_ids]
    if not have:
        raise SessionError(f"none of the elements the rig map binds ({', '.join(bound)}) is connected "
                           f"(the brick has: {', '.join(sorted(stream_ids)) or 'nothing'})")
    return have, missing


class LiveSession:
    """Turns samples and touch events into live-link messages.

    Parameters
    ----------
    rigmap_doc : dict
        The validated rig map (the one Blender has loaded).
    client
        Anything with ``send_values(values)``, ``command(name, wait, **args)`` and
        ``errors`` (a :class:`~blender.livelink.client.LiveLinkClient`).
    stream_ids : iterable of str
        Element ids the brick streams.
    configuration : str, optional
        Name or voice phrase of the configuration to start in (default: the first).
    """

    def __init__(self, rigmap_doc, client, stream_ids, configuration=None):
        self.doc, self.client = rigmap_doc, client
        self.send_ids, self.missing = plan_elements(rigmap_doc, stream_ids)
        self._send_set = set(self.send_ids)
        self.stats = SessionStats()
        self.recording = False
        self.config = self._find(configuration) if configuration else _configurations(rigmap_doc)[0]
        for c in _configurations(rigmap_doc):
            for element, name in (c.get("commands") or {}).items():
                if name not in TOUCH_COMMANDS:
                    raise SessionError(f"configuration {c['name']!r}: {element} runs {name!r}, which Waldo does not "
                                       f"know (use one of: {', '.join(sorted(TOUCH_COMMANDS))})")
        self._seen_errors = 0
        self.latest = {}           # element id -> last fresh reading sent
        self.offsets = {}          # element id -> registration offset sent to Blender (the rest pose)

    def unregistered(self):
        """Bound, connected elements with no fresh reading yet (registering now would leave them out)."""
        return [e for e in self.send_ids if e not in self.latest]

    def _find(self, name):
        for c in _configurations(self.doc):
            if name in (c["name"], c.get("phrase")):
                return c
        raise SessionError(f"the rig map has no configuration {name!r} "
                           f"(it has: {', '.join(c['name'] for c in _configurations(self.doc))})")

    # ------------------------------------------------------------ start
    def start(self, offsets=None):
        """Select the starting configuration in Blender and, given ``offsets``, register them (waits for acks)."""
        self.client.command("configuration", name=self.config["name"])
        if offsets:
            self.register(offsets)

    def register(self, values):
        """Make ``values`` (element id -> reading) the rest-pose offsets in Blender (waits for the ack)."""
        clean = {k: float(v) for k, v in values.items()
                 if k in self._send_set and isinstance(v, (int, float)) and math.isfinite(v)}
        if not clean:
            raise SessionError("no reading of a bound element to register")
        self.client.command("register", values=clean)
        self.offsets.update(clean)
        return clean

    # ------------------------------------------------------------ stream
    def values_of(self, sample_values):
        """The bound elements' finite readings in a sample (None and NaN left out)."""
        return {k: v for k, v in sample_values.items()
                if k in self._send_set and isinstance(v, (int, float)) and not isinstance(v, bool)
                and math.isfinite(v)}

    def on_sample(self, sample):
        """Send a fresh sample's readings; stale samples are counted, not sent."""
        if sample.stale:
            self.stats.stale += 1
            return None
        values = self.values_of(sample.values)
        if not values:
            return None
        self.latest.update(values)
        self.stats.frames += 1
        return self.client.send_values(values, t=sample.t)

    def on_event(self, event):
        """A touch press runs the active configuration's command for that sensor; returns its seq or None."""
        if event.state != "pressed":
            return None
        self.stats.presses += 1
        name = (self.config.get("commands") or {}).get(event.element)
        if name is None:
            return None
        cmd, args = TOUCH_COMMANDS[name]
        if name == "toggle_record":
            self.recording = not self.recording
            args = {"on": self.recording}
        elif name == "next_configuration":
            confs = _configurations(self.doc)
            self.config = confs[(confs.index(self.config) + 1) % len(confs)]
            args = {"name": self.config["name"]}
        self.stats.commands += 1
        return self.client.command(cmd, wait=False, **args)

    def on_voice(self, command):
        """Send a voice command (:class:`assist.speech.grammar.Command`), not waiting; returns its seq.

        A configuration phrase switches the active configuration; "register" / "reset" sends the
        latest readings as the rest pose (paper §5.2).  :class:`SessionError` when the live link
        lacks the command (an older protocol) or there is no reading to register yet.
        """
        from waldo.blender.livelink.protocol import COMMANDS
        name, args = command.name, dict(command.args)
        if name not in COMMANDS:
            raise SessionError(f"{command.phrase!r}: the live link (protocol v1) has no {name!r} command")
        if name == "configuration":
            self.config = self._find(args["name"])
        elif name == "record":
            self.recording = bool(args["on"])
        elif name == "register":
            if not self.latest:
                raise SessionError(f"{command.phrase!r}: no reading of a bound element to register yet")
            args = {"values": dict(self.latest)}
        self.stats.commands += 1
        self.stats.voice += 1
        return self.client.command(name, wait=False, **args)

    def collect_refusals(self):
        """New error replies from Blender since the last call (also kept in ``stats.refused``)."""
        new = self.client.errors[self._seen_errors:]
        self._seen_errors += len(new)
        reasons = [e.get("reason", "refused") for e in new]
        self.stats.refused.extend(reasons)
        return reasons
