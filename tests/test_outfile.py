"""waldo.mapping.outfile: no file the user made is overwritten without a backup, and no backup is lost."""
import os

import pytest

from waldo.mapping.outfile import backup_existing, write_text_atomic


def test_backups_are_numbered_and_never_overwritten(tmp_path):
    p = tmp_path / "rig.json"
    assert write_text_atomic(p, "one") is None
    assert write_text_atomic(p, "two") == tmp_path / "rig.json.bak"
    assert write_text_atomic(p, "three") == tmp_path / "rig.json.bak.1"
    assert write_text_atomic(p, "four") == tmp_path / "rig.json.bak.2"
    contents = {q.name: q.read_text(encoding="utf-8") for q in tmp_path.iterdir()}
    assert contents == {"rig.json": "four", "rig.json.bak": "one", "rig.json.bak.1": "two",
                        "rig.json.bak.2": "three"}


def test_unchanged_text_makes_no_backup(tmp_path):
    p = tmp_path / "a" / "b.json"                # parents are made
    write_text_atomic(p, "same")
    mtime = p.stat().st_mtime_ns
    assert write_text_atomic(p, "same") is None          # byte-identical: no .bak piles up (make demo twice)
    assert sorted(q.name for q in p.parent.iterdir()) == ["b.json"] and p.stat().st_mtime_ns == mtime
    assert write_text_atomic(p, "same", skip_unchanged=False) is not None   # asked: the old file is still kept
    assert write_text_atomic(p, "other") is not None                       # changed: kept as a backup
    assert sorted(q.name for q in p.parent.iterdir()) == ["b.json", "b.json.bak", "b.json.bak.1"]


def test_install_file_skips_identical_bytes_and_backs_up_the_rest(tmp_path):
    from waldo.mapping.outfile import install_file, temporary_name
    p = tmp_path / "w.zip"
    p.write_bytes(b"PK\x03\x04 old")
    t = temporary_name(p)
    assert t.parent == tmp_path and t.name.startswith(".") and t.suffix == ".zip"
    t.write_bytes(b"PK\x03\x04 old")
    assert install_file(t, p) is None and not t.exists() and os.listdir(tmp_path) == ["w.zip"]
    t.write_bytes(b"PK\x03\x04 new")
    assert install_file(t, p) == tmp_path / "w.zip.bak"
    assert p.read_bytes().endswith(b"new") and (tmp_path / "w.zip.bak").read_bytes().endswith(b"old")


def test_backup_of_missing_file_is_none_and_failed_write_keeps_the_original(tmp_path):
    assert backup_existing(tmp_path / "nothing") is None
    with pytest.raises(IsADirectoryError):
        write_text_atomic(tmp_path, "x")
    p = tmp_path / "keep.txt"
    p.write_text("precious", encoding="utf-8")
    with pytest.raises(TypeError):                    # the new text cannot be written: nothing is moved
        write_text_atomic(p, b"bytes are not text")
    assert p.read_text(encoding="utf-8") == "precious"
    assert not (tmp_path / "keep.txt.bak").exists()
    assert os.listdir(tmp_path) == ["keep.txt"]          # no temporary file left behind


def test_a_folder_given_as_an_output_file_is_refused_and_left_alone(tmp_path):
    from waldo.mapping.outfile import OutputIsAFolder, backup_existing
    d = tmp_path / "d2"
    d.mkdir()
    (d / "notes.txt").write_text("mine")
    with pytest.raises(OutputIsAFolder, match="is a folder"):
        backup_existing(d)
    assert (d / "notes.txt").read_text() == "mine" and not (tmp_path / "d2.bak").exists()


def test_cli_refuses_a_folder_as_output_everywhere(tmp_path, capsys):
    from waldo.assist.cli import main
    d = tmp_path / "adir"
    d.mkdir()
    (d / "notes.txt").write_text("mine")
    assert main(["blender-addon", "-o", str(d)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir"] and (d / "notes.txt").read_text() == "mine"
