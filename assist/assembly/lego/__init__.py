"""The prop in real LEGO parts (LDraw): joint blocks, the model file, parts list, tags (docs/assembly.md)."""
from .design import LegoProp, design_prop, to_ldraw  # noqa: F401
