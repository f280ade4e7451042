"""The first hour's messages (issue 12 item 6): a wrong kind of file is named for what it is, an empty file
is said to be empty, and the grammar reads right — each a single `waldo:` line with exit 2."""
import zlib

import pytest

from waldo.assist.cli import main


def _png_bytes():
    # a real 1x1 PNG, built from the PNG spec's chunks (signature, IHDR, IDAT, IEND)
    import struct

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\x00\x00")) + chunk(b"IEND", b""))


@pytest.mark.parametrize("content, expect", [
    (_png_bytes(), "not a JSON file (it looks like a PNG image)"),
    (b"", "the file is empty"),
    (b"  \n", "the file is empty"),
    (b"[1, 2]", "an armature file must hold a JSON object"),
])
def test_map_names_what_is_wrong_with_the_file(tmp_path, capsys, content, expect):
    f = tmp_path / "in.json"
    f.write_bytes(content)
    assert main(["map", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("waldo: ") and expect in err, err
    assert "UnicodeDecodeError" not in err and f"{f}: {f}" not in err
