"""The one atomic write (platform/fileio.py): flushed to disk before the rename, the usual mode,
nothing left behind when the write fails; checkpoints and videos go through it."""

import os
import stat

import pytest
import torch

from hpsp.agents.mdsl.policy import atomic_torch_save
from hpsp.platform import fileio
from hpsp.platform.fileio import atomic_write_bytes, atomic_write_text


def test_a_write_is_synced_before_it_replaces_the_old_file(tmp_path, monkeypatch):
    order = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(fileio.os, "fsync", lambda fd: (order.append("fsync"), real_fsync(fd)))
    monkeypatch.setattr(fileio.os, "replace",
                        lambda a, b: (order.append("replace"), real_replace(a, b)))  # fmt: skip
    path = tmp_path / "sub" / "results.json"
    atomic_write_text(path, "old")
    atomic_write_bytes(path, b"new")
    assert path.read_bytes() == b"new" and order == ["fsync", "replace"] * 2
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask  # as a plain open makes it
    atomic_torch_save(tmp_path / "w.pt", {"x": torch.ones(2)})
    assert order[-2:] == ["fsync", "replace"], "checkpoints take the same path"


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "results.json"
    atomic_write_text(path, "old")

    def broken(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fileio.os, "fsync", broken)
    with pytest.raises(OSError, match="No space left"):
        atomic_write_text(path, "new")
    assert path.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == [path.name]
