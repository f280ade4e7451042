"""Errors the CLI reports as one line on stderr with exit code 2 (never a traceback)."""
from waldo.mapping.errors import MappingError


class UserError(Exception):
    """A problem the user can fix (bad file, missing device, bad option)."""


def user_errors() -> tuple:
    """The exception types the CLI reports as ``waldo: message`` (imported when first needed: the device
    packages they live in are slow to import, and most commands never raise them)."""
    from waldo.blender.files import BlenderFileError
    from waldo.capture.rgbd.errors import RGBDError
    from waldo.render.ldraw.library import LDrawMissing
    return (UserError, MappingError, BlenderFileError, RGBDError, LDrawMissing)


def __getattr__(name):                     # assist.errors.USER_ERRORS, computed on first use
    if name == "USER_ERRORS":
        return user_errors()
    raise AttributeError(name)
