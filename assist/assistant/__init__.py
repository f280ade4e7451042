"""The assistant view (``waldo assist``, docs/assistant.md): one live page for assembly, rest-pose alignment
and posing.

* :mod:`.server` - the aiohttp web + WebSocket server (127.0.0.1, one-time token, Origin check, limits);
* :mod:`.engine` - the session: camera and brick threads, the three stages, the frame loop;
* :mod:`.compose` - what is drawn on a camera frame (tags, ghost, bones, arrows) and the side-by-side view;
* :mod:`.ghost` - the next step's part in real LDraw geometry at its pose on the tracked parent;
* :mod:`.devices` - the brick and camera behind the session, with their faults;
* :mod:`.scenes` - rendered scenes of a plan's prop being built (test and demo equipment).
"""
