"""The replay of a short run opened in headless Chromium (DevTools protocol over a pipe).

Checks: no console errors; the plot holds the expected frames and traces; the
``#frame=N`` hash sets the slider; a screenshot is not blank and changes when
the slider moves; the camera survives animation; playback follows the clock.
Skipped when no Chromium is installed (``.ci/run`` installs Debian's package).
"""

from __future__ import annotations

import dataclasses
import io
import json
import time
from pathlib import Path

import numpy as np
import pytest

from tubeavoid.viz.browser import Browser, chromium_path, file_url

pytestmark = pytest.mark.skipif(
    chromium_path() is None,
    reason="no chromium on PATH (Debian: apt-get install chromium; .ci/run installs it): "
    "the replay cannot be opened in a browser here",
)

READY = "window.__replayStatus && window.__replayStatus.ready"
FRAME = 55  # 5.5 s: all three obstacles tracked, the vehicle avoiding


@pytest.fixture(scope="module")
def opened(tmp_path_factory):
    pytest.importorskip("plotly")
    from tubeavoid.scenario import load_scenario
    from tubeavoid.sim import simulate
    from tubeavoid.viz.replay import build_replay, write_replay

    scen = dataclasses.replace(load_scenario("sim2"), duration_s=7.0)
    result = simulate(scen, "tube")
    path = tmp_path_factory.mktemp("replay") / "sim2.html"
    info = write_replay(result, path, lidar=scen.params.sensor)
    built = build_replay(result, lidar=scen.params.sensor)
    out = {"info": info, "built": built, "status": {}, "png": {}, "open_s": {}}
    with Browser(1400, 800) as browser:
        for f in (0, FRAME):
            out["open_s"][f] = browser.open(file_url(path, f"frame={f}"), READY, timeout=90)
            out["status"][f] = json.loads(browser.evaluate("JSON.stringify(window.__replayStatus)"))
            out["png"][f] = browser.screenshot()
        out["legend"] = _legend_click(browser)
        out["camera"] = _camera_after_animation(browser)
        out["playback"] = _playback(browser)
        out["console"] = list(browser.console)
    return out


def _legend_click(browser: Browser) -> dict:
    """Click the HTML legend's "candidates pruned" row twice; the trace's visibility."""
    row = ("Array.prototype.find.call(document.querySelectorAll('#legend .lg'), "
           "function (e) { return e.textContent === 'candidates pruned'; })")
    index = browser.evaluate(f"Number({row}.getAttribute('data-traces'))")
    visible = "document.getElementById('replay').data[" + str(index) + "].visible"
    browser.evaluate(f"{row}.click()")
    time.sleep(0.3)
    hidden = browser.evaluate(f"String({visible})")
    browser.evaluate(f"{row}.click()")
    time.sleep(0.3)
    return {"index": index, "hidden": hidden, "shown": browser.evaluate(f"String({visible})")}


def _camera_after_animation(browser: Browser) -> tuple[dict, dict]:
    eye = {"x": 1.7, "y": 0.4, "z": 0.9}
    update = json.dumps({"scene.camera.eye": eye})
    browser.evaluate(
        f"Plotly.relayout(document.getElementById('replay'), {update})"
        ".then(function () { return window.replay.goTo(10); })"
        ".then(function () { return window.replay.goTo(40); })"
    )
    got = browser.evaluate("JSON.stringify(document.getElementById('replay')"
                           "._fullLayout.scene.camera.eye)")
    return eye, json.loads(got)


def _playback(browser: Browser) -> dict:
    browser.evaluate("window.replay.goTo(0)")
    t0 = time.perf_counter()
    browser.evaluate("window.replay.play(4.0)")
    time.sleep(1.5)
    f_play = browser.evaluate("window.__replayStatus.frame")
    browser.evaluate("window.replay.pause()")
    wall = time.perf_counter() - t0
    f_paused = browser.evaluate("window.__replayStatus.frame")
    time.sleep(0.6)
    return {"wall_s": wall, "frame_playing": f_play, "frame_paused": f_paused,
            "frame_later": browser.evaluate("window.__replayStatus.frame")}


def _image(png: bytes) -> np.ndarray:
    from matplotlib import image

    return image.imread(io.BytesIO(png), format="png")[..., :3]


def test_page_renders_without_console_errors(opened):
    for f, status in opened["status"].items():
        assert status["ready"] and status["errors"] == [], (f, status["errors"])
    bad = [c for c in opened["console"] if c[0] in ("error", "exception", "assert")]
    assert bad == []
    assert all(s["webgl"] for s in opened["status"].values())


def test_plot_holds_the_frames_and_traces(opened):
    info, built = opened["info"], opened["built"]
    assert info.n_frames == 71 and info.n_traces == 22  # 7 s at 10 Hz; 19 + 1 per obstacle
    for f, status in opened["status"].items():
        assert status["n_frames"] == info.n_frames
        assert status["n_traces"] == info.n_traces
        assert status["frame"] == status["slider_active"] == f  # the hash set the slider
    # the drawn traces hold the numbers of points of that frame
    frame = built["figure"]["frames"][FRAME]
    counts = opened["status"][FRAME]["trace_points"]
    for i, d in zip(frame["traces"], frame["data"], strict=True):
        assert counts[i] == len(d["x"]), built["names"][i]
    lidar = built["names"].index("LiDAR points (scan)")
    assert 100 < counts[lidar] <= 300


def test_screenshot_not_blank_and_moves_with_the_slider(opened):
    a, b = _image(opened["png"][0]), _image(opened["png"][FRAME])
    assert a.shape == b.shape == (800, 1400, 3)
    scene = (slice(80, 640), slice(0, 880))  # the 3-D view
    sep = (slice(60, 420), slice(920, 1400))  # the separation plot
    for img in (a, b):
        ink = np.any(img[scene] < 0.9, axis=2).mean()
        assert ink > 0.01  # axes, grid, spheres drawn by WebGL (a blank canvas: 0)
        colour = (img[scene].max(axis=2) - img[scene].min(axis=2)) > 0.25
        assert colour.mean() > 0.001  # coloured obstacles, not only grey axes
    changed_scene = np.any(np.abs(a[scene] - b[scene]) > 0.1, axis=2).mean()
    changed_sep = np.any(np.abs(a[sep] - b[sep]) > 0.1, axis=2).mean()
    assert changed_scene > 0.01 and changed_sep > 0.001  # the scene and the cursor moved


def test_html_legend_toggles_its_trace(opened):
    leg = opened["legend"]
    assert opened["info"].trace_names[leg["index"]] == "candidates pruned"
    assert leg["hidden"] == "false" and leg["shown"] == "true"


def test_camera_survives_animation(opened):
    wanted, got = opened["camera"]
    for k in "xyz":
        assert got[k] == pytest.approx(wanted[k], abs=1e-6)


def test_playback_follows_the_clock(opened):
    p = opened["playback"]
    # 4x real time at 10 frames per simulated second: at most 40 frames per wall second
    assert 0 < p["frame_playing"] <= 40 * p["wall_s"] + 1
    assert p["frame_later"] == p["frame_paused"]  # pause stops it


# --------------------------------------------------------------- static world
# A ground, a pole and a yawed wall beside the straight flight (tests/data).
STREET = (Path(__file__).parents[1] / "data" / "street.toml").read_text(encoding="utf-8")
STATICS = ("ground", "poles (cylinders)", "walls, buildings (boxes)")


@pytest.fixture(scope="module")
def street_page(tmp_path_factory):
    """The replay of a run among statics: status, and screenshots with and without them."""
    pytest.importorskip("plotly")
    from tubeavoid.scenario import load_scenario
    from tubeavoid.sim import simulate
    from tubeavoid.viz.replay import write_replay

    folder = tmp_path_factory.mktemp("street")
    (folder / "street.toml").write_text(STREET, encoding="utf-8")
    scen = load_scenario(str(folder / "street.toml"))
    info = write_replay(simulate(scen, "none"), folder / "street.html")
    idx = [info.trace_names.index(n) for n in STATICS]
    with Browser(1400, 800) as browser:
        browser.open(file_url(info.path, "frame=10"), READY, timeout=90)
        status = json.loads(browser.evaluate("JSON.stringify(window.__replayStatus)"))
        shown = browser.screenshot()
        browser.evaluate(f"Plotly.restyle(document.getElementById('replay'), {{visible: false}}, "
                         f"{json.dumps(idx)}).then(function () {{ return 0; }})")
        time.sleep(0.3)
        hidden = browser.screenshot()
        console = list(browser.console)
    return {"info": info, "idx": idx, "status": status, "shown": shown, "hidden": hidden,
            "console": console}


def test_statics_are_drawn_without_errors(street_page):
    status, info = street_page["status"], street_page["info"]
    assert status["ready"] and status["errors"] == [] and status["webgl"]
    assert not [c for c in street_page["console"] if c[0] in ("error", "exception", "assert")]
    # 20 for one obstacle, 3 meshes, 2 point sets, the separation to the statics
    assert status["n_traces"] == info.n_traces == 26
    ground, poles, boxes = (status["trace_points"][i] for i in street_page["idx"])
    assert (ground, poles, boxes) == (4, 34, 8)  # a flat ground's quad, 16-sided pole, 8 corners
    assert info.scans_matching == info.scans_checked > 0
    a, b = _image(street_page["shown"]), _image(street_page["hidden"])
    scene = (slice(80, 640), slice(0, 880))
    changed = np.any(np.abs(a[scene] - b[scene]) > 0.1, axis=2).mean()
    assert changed > 0.05  # the ground, the pole and the wall cover a good part of the view
