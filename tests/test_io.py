"""Atomic output: a path that is not a regular file is written, never replaced."""

from __future__ import annotations

import os
import stat
import threading

import pytest

from prrucal.io import write_text


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes")
def test_a_named_pipe_is_written_not_replaced(tmp_path):
    # like -o /dev/null: replacing it by a regular file (as root) would break the system
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[str] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()), daemon=True)
    reader.start()
    write_text(fifo, "pose_id,d1\n")
    reader.join(timeout=10)
    assert got == ["pose_id,d1\n"]
    assert stat.S_ISFIFO(fifo.stat().st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]  # no temporary file
