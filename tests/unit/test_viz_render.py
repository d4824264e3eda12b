"""Rendering: PNG sizes, no pyplot state, no matplotlib in `import tubeavoid`."""

from __future__ import annotations

import dataclasses
import struct
import subprocess
import sys

import numpy as np
import pytest

from tubeavoid.scenario import load_scenario
from tubeavoid.sim import simulate
from tubeavoid.viz import figures as F
from tubeavoid.viz import scene as V
from tubeavoid.viz import series as S
from tubeavoid.viz.style import DPI


def _png_size(path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


@pytest.fixture(scope="module")
def run():
    return simulate(dataclasses.replace(load_scenario("sim1"), duration_s=5.0), "tube")


def test_import_tubeavoid_does_not_load_matplotlib():
    code = ("import sys, tubeavoid, tubeavoid.reproduce, tubeavoid.sim.events, tubeavoid.paper; "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_separation_and_speed_pngs(run, tmp_path):
    import matplotlib.pyplot as plt

    open_before = plt.get_fignums()
    marks = S.event_marks(run, "tube", [("A", "detected", 3.4, 3.35)])
    p = F.render_separation({"tube": S.separation_series(run)}, "sep", tmp_path / "s.png", marks)
    w, h = _png_size(p)
    assert (w, h) == (round(11.5 * DPI), round(8.0 * DPI))
    p = F.render_speed({"tube": S.speed_series(run)}, "speed", tmp_path / "v.png", 3.4, marks)
    assert _png_size(p)[0] == round(10.5 * DPI)
    assert plt.get_fignums() == open_before  # renderers leave no pyplot figure behind


def test_construction_and_trajectory_pngs(run, tmp_path):
    g = int(np.argmax(run.dec_avoid))
    cs = S.construction_series(run, g, load_scenario("sim1").params.guidance)
    p = V.render_construction(cs, "tube", tmp_path / "c.png", paper_point=(17.7, -3.8, -2.4))
    assert p.stat().st_size > 20_000  # thousands of candidates drawn
    traj = S.trajectory_series({"tube": run}, [], [("now", 4.0, None, None)])
    p = V.render_trajectory_views(traj, "views", tmp_path / "t.png")
    w, h = _png_size(p)
    assert w == round(12.8 * DPI) and 300 < h < 2000


def test_animation_frames(run, tmp_path):
    from PIL import Image

    from tubeavoid.viz.animation import animate_run, frame_ticks

    ticks = frame_ticks(run, 1.0)
    assert ticks[0] == 0 and ticks[-1] == run.t.size - 1
    assert np.all(np.diff(ticks) <= round(1.0 / run.dt))
    p = animate_run(run, tmp_path / "a.gif", "short", step_s=1.0, fps=4)
    with Image.open(p) as im:
        assert im.n_frames == ticks.size


def test_every_registered_algorithm_has_its_own_campaign_colour():
    from tubeavoid.guidance.registry import ALGORITHMS
    from tubeavoid.viz.campaign_plots import COLORS

    assert set(ALGORITHMS) <= set(COLORS)
    assert len({COLORS[a] for a in ALGORITHMS}) == len(ALGORITHMS)
