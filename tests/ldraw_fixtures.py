"""Shared by the LDraw tests: the installed library, or a skip saying how to get one."""
import pytest

from render.ldraw import Library, LDrawMissing


@pytest.fixture(scope="module")
def lib():
    """The LDraw library (`make deps` installs it; LDRAWDIR picks another)."""
    try:
        return Library()
    except LDrawMissing as e:
        pytest.skip(str(e))
