"""The LDraw part library: reader, colours, flattened part meshes, connection points, drawing.

See docs/ldraw.md.  Entry points: :func:`find_library`, :class:`Library` (``part``,
``read_model``), :func:`render_placements`, :func:`placement_mask`; LeoCAD in :mod:`.leocad`.
"""
from .library import Library, LDrawMissing, Model, Part, Placement, find_library  # noqa: F401
from .connections import Connection  # noqa: F401
