"""Shared by the LDraw tests: the installed library, or a skip saying how to get one."""
import pytest

from waldo.render.ldraw import Library, LDrawMissing


@pytest.fixture(scope="session")
def lib():
    """The LDraw library (`make deps` installs it; LDRAWDIR picks another), one for the whole
    session, without the disk cache (tests write nothing under the user's home)."""
    try:
        return Library(disk_cache=False)
    except LDrawMissing as e:
        pytest.skip(str(e))
