"""Options of a mapping run (paper §4.1.1) and the seven metric weights (§4.2)."""
from __future__ import annotations

from dataclasses import dataclass, field

from .errors import MappingError
from .similarity import PAPER_ITERATIONS

MODES = ("tui", "nui", "tui+nui")
WEIGHT_NAMES = ("node", "coverage", "range", "annoyance", "chain", "symmetry", "partitions")


MAX_WEIGHT = 1e6      # costs are sums of [0, 1] metrics times weights: far below float overflow


def _check_weight(name, v):
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not 0 <= v <= MAX_WEIGHT:
        raise MappingError(f"weight {name} must be a number from 0 to {MAX_WEIGHT:g}, got {v!r}")


def default_weights():
    return {w: 1.0 for w in WEIGHT_NAMES}


@dataclass(frozen=True)
class MappingOptions:
    """How to map.

    mode : "tui", "nui" or "tui+nui"
    po : bool
        P|O control (orientation and position separately) instead of P&O.
    symmetry : bool
        Consider symmetries: apply the .L/.R partitioning rules.
    weights : dict
        Weights of node similarity, DOF coverage, component range, component
        annoyance, position in chain, symmetry and partition count.
    iterations : int
        Node-similarity iterations (paper: 11).
    ns_scale : {"max", "l2"}
        Node-similarity scaling (:func:`mapping.similarity.similarity`):
        best match = 1 as the paper describes (default), or the original's
        unit norm.
    nui_node_boost : float
        Factor on the node-similarity weight in NUI mode (the paper raises it
        because the Kinect skeleton's topology is fixed; it does not say by how
        much).
    pins : tuple of (channel id, bone, "rot"|"loc", axis)
        Manual bindings the solver must keep.
    forbids : tuple of (channel id, bone)
        Pairings the solver must not use.
    gains : tuple of (channel id, ("value", g) | ("gear", radius_m))
        Gain overrides (:func:`mapping.gains.parse_gains`).
    paper_euler : bool
        Also offer proper-Euler sequences (``xyx``...) for 3-rotation bones, as
        the paper's templates do; they are singular at the rest pose, so by
        default only the bone's own Tait-Bryan order is used.
    """
    mode: str = "tui+nui"
    po: bool = False
    symmetry: bool = True
    weights: dict = field(default_factory=default_weights)
    iterations: int = PAPER_ITERATIONS
    ns_scale: str = "max"
    nui_node_boost: float = 2.0
    pins: tuple = ()
    forbids: tuple = ()
    paper_euler: bool = False
    gains: tuple = ()

    def __post_init__(self):
        if self.mode not in MODES:
            raise MappingError(f"unknown mode {self.mode!r} (use one of {', '.join(MODES)})")
        if self.ns_scale not in ("max", "l2"):
            raise MappingError(f"node-similarity scale must be 'max' or 'l2', not {self.ns_scale!r}")
        bad = set(self.weights) - set(WEIGHT_NAMES)
        if bad:
            raise MappingError(f"unknown weight(s) {', '.join(sorted(bad))} (known: {', '.join(WEIGHT_NAMES)})")
        for k, v in self.weights.items():
            _check_weight(k, v)
        object.__setattr__(self, "weights", {**default_weights(), **self.weights})


def parse_weights(text):
    """``"node=1,coverage=0.5"`` -> dict; errors are :class:`MappingError`."""
    out = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        if "=" not in item:
            raise MappingError(f"weight {item.strip()!r}: write name=value (names: {', '.join(WEIGHT_NAMES)})")
        k, v = item.split("=", 1)
        k = k.strip()
        if k not in WEIGHT_NAMES:
            raise MappingError(f"unknown weight {k!r} (known: {', '.join(WEIGHT_NAMES)})")
        try:
            out[k] = float(v)
        except ValueError:
            raise MappingError(f"weight {k}: {v.strip()!r} is not a number") from None
        _check_weight(k, out[k])
    return out
