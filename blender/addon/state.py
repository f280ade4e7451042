"""Runtime state of the add-on (not saved in .blend files)."""

# runtime state (not saved in .blend files)
STATE = {"rigmap": None, "poser": None, "server": None, "clipboard": None, "recorder": None, "path": "",
         "assistant": None, "assistant_log": [], "assistant_token": None, "follower": None}
