"""boom_slope.files: whole or nothing, with the umask's permissions."""
from __future__ import annotations

import os
import stat

import pytest

from boom_slope.files import replacing, staged_dir, staged_file, umask


@pytest.fixture
def team_umask():
    old = os.umask(0o022)
    yield 0o022
    os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_a_replaced_file_has_the_umasks_permissions(tmp_path, team_umask):
    target = tmp_path / "model.yaml"
    with replacing(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".model.yaml.")
        tmp.write_text("fn: 1.0\n")
    assert target.read_text() == "fn: 1.0\n"
    assert _mode(target) == 0o644  # not tempfile's 0600
    assert [p.name for p in tmp_path.iterdir()] == ["model.yaml"]
    assert umask() == team_umask  # reading the umask left it as it was


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "fig.png"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError), replacing(target, ".png") as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("the plot failed")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]


def test_staged_file_and_folder_sit_beside_their_target(tmp_path, team_umask):
    f = staged_file(tmp_path / "a.png", ".png")
    d = staged_dir(tmp_path / "bags")
    assert f.parent == d.parent == tmp_path
    assert f.name.startswith(".a.png.") and f.suffix == ".png" and d.name.startswith(".bags.")
    assert _mode(f) == 0o644 and _mode(d) == 0o755
