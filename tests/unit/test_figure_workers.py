"""make_figures' worker processes: every figure drawn, in order, by a forked process."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from tubeavoid.reproduce.figures import _render_all


def _writer(tag: str):
    def render(path: Path) -> Path:
        path.write_text(f"{tag} {os.getpid()}")
        return path

    return render


def _specs(n: int) -> list:
    return [(f"fig{i:02d}.txt", "desc", "Fig. 1", _writer(f"f{i}")) for i in range(n)]


@pytest.mark.parametrize("workers", [1, 2])
def test_paths_come_back_in_spec_order_each_file_written_once(tmp_path, workers):
    specs = _specs(7)
    paths = list(_render_all(specs, tmp_path, workers))
    assert paths == [tmp_path / name for name, *_ in specs]
    pids = set()
    for i, p in enumerate(paths):
        tag, pid = p.read_text().split()
        assert tag == f"f{i}"
        pids.add(int(pid))
    if workers == 1 or sys.platform != "linux":
        assert pids == {os.getpid()}
    else:  # drawn by the forked workers, not by this process
        assert os.getpid() not in pids and 1 <= len(pids) <= 2


def test_a_failing_figure_raises_in_the_caller(tmp_path):
    def broken(path: Path) -> Path:
        raise ValueError("no such series")

    specs = _specs(3) + [("bad.txt", "desc", "Fig. 2", broken)]
    with pytest.raises(ValueError, match="no such series"):
        list(_render_all(specs, tmp_path, 2))
