"""Atomic writes: the final name holds either the old file or the whole new one, never a part."""

from __future__ import annotations

import pytest

from missionplanner.fileio import atomic_path, write_atomic


def test_write_replaces_whole_file(tmp_path):
    out = tmp_path / "sub" / "m.plan"
    write_atomic(out, "first")
    write_atomic(out, b"second")
    assert out.read_text() == "second"
    assert [p.name for p in out.parent.iterdir()] == ["m.plan"]


def test_failure_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    out = tmp_path / "maps.npz"
    out.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(out) as tmp:
        assert tmp.suffix == ".npz" and not tmp.exists()
        tmp.write_text("half")
        raise RuntimeError("writer crashed")
    assert out.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["maps.npz"]
