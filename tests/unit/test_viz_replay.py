"""The replay's figure: geometry of what each frame draws, decimation, candidates, the page."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest
from click.testing import CliRunner

from tubeavoid.scenario import load_scenario
from tubeavoid.sim import simulate
from tubeavoid.sim.events import extract_events
from tubeavoid.sim.result import RunResult
from tubeavoid.viz import replay as rp

UP = np.array([1.0, 1.0, -1.0])  # NED -> plot (north, east, altitude)


@pytest.fixture(scope="module")
def sim2() -> tuple:
    scen = dataclasses.replace(load_scenario("sim2"), duration_s=7.0)
    return scen, simulate(scen, "tube")


@pytest.fixture(scope="module")
def built(sim2) -> dict:
    scen, result = sim2
    return rp.build_replay(result, lidar=scen.params.sensor)


def _trace(built: dict, name: str) -> int:
    return built["names"].index(name)


def _frame_trace(built: dict, f: int, name: str) -> dict:
    i = _trace(built, name)
    frame = built["figure"]["frames"][f]
    return frame["data"][frame["traces"].index(i)]


def _pts(d: dict) -> np.ndarray:
    return np.column_stack([d["x"], d["y"], d["z"]]).astype(float)


RS = "r_s spheres (grey: no track)"


def _sphere_block(d: dict, n: int) -> np.ndarray:
    """Vertices of the n-th drawn obstacle in a merged sphere mesh."""
    nv = len(rp.unit_sphere()[0])
    return _pts(d)[n * nv:(n + 1) * nv]


# ----------------------------------------------------------------- helpers
def test_unit_sphere_is_a_closed_outward_mesh():
    v, f = rp.unit_sphere(16, 9)
    assert v.shape == (16 * 8 + 2, 3) and f.shape == (2 * 16 * 8, 3)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-12)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    normal = np.cross(b - a, c - a)
    assert np.all(np.einsum("ij,ij->i", normal, a + b + c) > 0)  # outward
    # closed: every edge is used once in each direction
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    fwd = {tuple(e) for e in edges.tolist()}
    assert len(fwd) == len(edges) and all((j, i) in fwd for i, j in fwd)
    # volume of the inscribed polyhedron: below the ball's, within 10 %
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0
    assert 0.9 * 4.0 / 3.0 * np.pi < vol < 4.0 / 3.0 * np.pi


def test_replay_ticks_at_ten_hertz_and_capped(sim2):
    _, result = sim2
    ticks = rp.replay_ticks(result, 10.0)
    assert ticks[0] == 0 and ticks[-1] == result.t.size - 1
    np.testing.assert_allclose(np.diff(result.t[ticks])[:-1], 0.1, atol=1e-9)
    assert len(ticks) == 71  # 7 s at 10 Hz, both ends
    capped = rp.replay_ticks(result, 10.0, max_frames=20)
    assert len(capped) <= 20 and capped[0] == 0 and capped[-1] == result.t.size - 1
    with pytest.raises(ValueError):
        rp.replay_ticks(result, 0.0)


def test_decimate_points_keeps_coverage_and_bound():
    p = np.arange(3000.0).reshape(1000, 3)
    d = rp.decimate_points(p, 300)
    assert len(d) == 250 and np.array_equal(d[0], p[0]) and np.array_equal(d[1], p[4])
    assert rp.decimate_points(p[:300], 300) is not None and len(rp.decimate_points(p[:300])) == 300
    assert len(rp.decimate_points(p, 0)) == 0


def test_regenerated_scans_are_the_logged_scans(sim2):
    scen, result = sim2
    idx = np.arange(result.scan_t.size)
    scans, matching = rp.regenerate_scans(result, idx, scen.params.sensor)
    # a noise-free run: every regenerated scan has the logged per-obstacle counts
    assert matching == result.scan_t.size == len(scans)
    s = int(np.argmax(result.scan_n_points))
    k = int(round(result.scan_t[s] / result.dt))
    pts = scans[s]
    assert len(pts) == result.scan_n_points[s] > 300
    d = np.linalg.norm(pts[:, None, :] - result.obstacle_centers[k][None], axis=2)
    np.testing.assert_allclose(np.min(d - result.radii, axis=1), 0.0, atol=1e-9)  # on a sphere
    assert np.all(np.linalg.norm(pts - result.position[k], axis=1) <= scen.params.sensor.range_m)


def test_scenario_lidar_is_the_packaged_sensor_without_noise(sim2):
    scen, result = sim2
    lidar = rp.scenario_lidar(result)
    assert lidar == dataclasses.replace(scen.params.sensor, range_noise_std_m=0.0,
                                        dropout_prob=0.0)


def test_shown_obstacles_keeps_the_closest(sim2):
    _, result = sim2
    assert rp.shown_obstacles(result).tolist() == [0, 1, 2]
    closest = int(np.argmin(result.separation.min(axis=0)))
    assert rp.shown_obstacles(result, 1).tolist() == [closest]


# ------------------------------------------------------------------ figure
def test_figure_counts_and_static_geometry(sim2, built):
    _, result = sim2
    fig = built["figure"]
    n_obs = len(result.radii)
    assert len(fig["data"]) == 19 + n_obs == len(built["names"])  # a curve per obstacle
    steps = fig["layout"]["sliders"][0]["steps"]
    assert len(fig["frames"]) == len(rp.replay_ticks(result)) == len(steps)
    assert len(built["animated"]) == 10
    # the spheres: one mesh of every true sphere, one of every r_s sphere
    verts, faces = rp.unit_sphere()
    for name in ("obstacles", RS):
        mesh = fig["data"][_trace(built, name)]
        assert mesh["type"] == "mesh3d" and len(mesh["i"]) == n_obs * len(faces)
        assert max(mesh["i"] + mesh["j"] + mesh["k"]) == n_obs * len(verts) - 1
    # one 3-D tick step on the three axes
    scene = fig["layout"]["scene"]
    assert len({scene[a]["dtick"] for a in ("xaxis", "yaxis", "zaxis")}) == 1
    for frame in fig["frames"]:
        assert frame["traces"] == list(built["animated"])
        assert len(frame["data"]) == len(frame["traces"])
    goal = fig["data"][_trace(built, "goal")]
    np.testing.assert_allclose(_pts(goal)[0], result.goal * UP)
    # the scene holds the whole path, altitude up
    scene = fig["layout"]["scene"]
    z = -result.position[:, 2]
    assert scene["zaxis"]["range"][0] < z.min() and z.max() < scene["zaxis"]["range"][1]
    hi_e, lo_e = scene["yaxis"]["range"]  # east drawn reversed
    assert hi_e > lo_e
    json.dumps(fig, allow_nan=False)  # valid JSON, no NaN


def test_frames_draw_the_logged_state(sim2, built):
    _, result = sim2
    ticks = rp.replay_ticks(result)
    verts, _ = rp.unit_sphere()
    for f in (0, 35, len(ticks) - 1):
        k = ticks[f]
        t = result.t[k]
        uav = _pts(_frame_trace(built, f, "vehicle"))[0]
        np.testing.assert_allclose(uav, result.position[k] * UP, atol=0.006)
        for j, r in enumerate(result.radii):
            sphere = _sphere_block(_frame_trace(built, f, "obstacles"), j)
            assert sphere.shape == verts.shape
            c = result.obstacle_centers[k, j] * UP
            np.testing.assert_allclose(np.linalg.norm(sphere - c, axis=1), r, atol=0.01)
        cursor = _frame_trace(built, f, "now")
        assert cursor["x"] == [t, t]
        pts = _pts(_frame_trace(built, f, "LiDAR points (scan)"))
        assert len(pts) <= rp.MAX_SCAN_POINTS
        s = int(np.searchsorted(result.scan_t, t + 1e-9)) - 1
        assert len(pts) == len(rp.decimate_points(np.zeros((result.scan_n_points[s], 3))))


def test_rs_sphere_follows_the_track_estimate(sim2, built):
    _, result = sim2
    ticks = rp.replay_ticks(result)
    f = int(np.searchsorted(result.t[ticks], 5.5))
    t = result.t[ticks[f]]
    step = int(np.searchsorted(result.step_t, t + 1e-9)) - 1
    rows = np.flatnonzero(result.track_step == step)
    for j in range(len(result.radii)):
        mine = rows[(result.track_truth_index[rows] == j) & result.track_usable[rows]]
        assert mine.size, f"obstacle {j} has a usable track at {t} s"
        r = mine[np.argmin(result.track_id[mine])]
        rs = _frame_trace(built, f, RS)
        sphere = _sphere_block(rs, j)
        centre = result.track_x[r, 0:3] * UP
        expected = result.track_radius[r] + result.safety_margin_m
        np.testing.assert_allclose(np.linalg.norm(sphere - centre, axis=1), expected, atol=0.01)
        assert f"obstacle {j + 1}: r_s = {expected:.2f} m from track {int(result.track_id[r])}" \
            in rs["hovertext"]
        nv = len(sphere)
        assert set(rs["intensity"][j * nv:(j + 1) * nv]) == {j}  # the obstacle's colour
    est = _pts(_frame_trace(built, f, "track estimates"))
    np.testing.assert_allclose(est, np.round(result.track_x[rows, 0:3] * UP, 2), atol=1e-9)
    # before any track: r_s is the true sphere inflated by the margin
    rs0 = _frame_trace(built, 0, RS)
    c0 = result.obstacle_centers[0, 0] * UP
    np.testing.assert_allclose(np.linalg.norm(_sphere_block(rs0, 0) - c0, axis=1),
                               result.radii[0] + result.safety_margin_m, atol=0.01)
    assert set(rs0["intensity"]) == {len(result.radii)}  # grey: drawn from the truth


def test_event_markers_are_the_extracted_events(sim2, built):
    _, result = sim2
    data = built["figure"]["data"]
    stars = data[_trace(built, "min separation")]
    events = [e for e in extract_events(result) if e.key == "min_separation"]
    np.testing.assert_allclose(stars["x"], [e.time_s for e in events], atol=0.006)
    np.testing.assert_allclose(stars["y"], [e.value for e in events], atol=0.006)
    np.testing.assert_allclose(
        stars["y"], [o["min_separation_m"] for o in result.summary()["obstacles"]], atol=0.006)
    lines = built["figure"]["layout"]["annotations"]
    starts = [e.time_s for e in extract_events(result) if e.key == "avoid_start"]
    assert [a["x"] for a in lines if a["text"] == "avoid start"] == starts
    margin = data[_trace(built, "safety margin 2 m")]
    assert margin["y"] == [2.0, 2.0]
    body = data[_trace(built, f"body radius {result.body_radius_m:g} m")]
    assert body["y"] == [result.body_radius_m] * 2


def test_aiming_point_shown_while_avoiding(sim2, built):
    _, result = sim2
    ticks = rp.replay_ticks(result)
    seen = 0
    for f, k in enumerate(ticks):
        g = int(np.searchsorted(result.dec_t, result.t[k] + 1e-9)) - 1
        aim = _pts(_frame_trace(built, f, "aiming point"))
        if g >= 0 and result.dec_avoid[g]:
            np.testing.assert_allclose(aim[1], result.dec_aiming[g] * UP, atol=0.006)
            seen += 1
        else:
            assert len(aim) == 0
    assert seen > 5


# ------------------------------------------------------------- candidates
def _with_candidates(result: RunResult) -> RunResult:
    """Synthetic candidates: three around each avoiding decision's aiming point, one pruned."""
    offsets, points, kept = [0], [], []
    for g in range(result.dec_t.size):
        if result.dec_avoid[g]:
            a = result.dec_aiming[g]
            points += [a, a + [0.0, 1.0, 0.0], a + [0.0, 0.0, -1.0]]
            kept += [True, True, False]
        offsets.append(len(points))
    return dataclasses.replace(
        result, dec_cand_offsets=np.array(offsets), dec_cand_points=np.array(points).reshape(-1, 3),
        dec_cand_kept=np.array(kept, dtype=bool))


def test_candidates_drawn_kept_and_pruned(sim2, tmp_path):
    scen, result = sim2
    withc = _with_candidates(result)
    # the new fields survive save/load
    back = RunResult.load(withc.save(tmp_path / "c.npz"))
    np.testing.assert_array_equal(back.dec_cand_points, withc.dec_cand_points)
    np.testing.assert_array_equal(back.dec_cand_kept, withc.dec_cand_kept)
    b = rp.build_replay(back, lidar=scen.params.sensor)
    ticks = rp.replay_ticks(result)
    n_avoid = 0
    for f, k in enumerate(ticks):
        g = int(np.searchsorted(result.dec_t, result.t[k] + 1e-9)) - 1
        kept = _pts(_frame_trace(b, f, "candidates kept"))
        pruned = _pts(_frame_trace(b, f, "candidates pruned"))
        if g >= 0 and result.dec_avoid[g]:
            a = result.dec_aiming[g] * UP
            np.testing.assert_allclose(kept, [a, a + [0, 1, 0]], atol=0.006)
            np.testing.assert_allclose(pruned, [a + [0, 0, 1]], atol=0.006)  # -z is up
            title = b["figure"]["frames"][f]["layout"]["title"]["text"]
            assert "3 logged with their verdicts: 2 kept, 1 pruned; 3 drawn (1 of them pruned)" \
                in title
            n_avoid += 1
        else:
            assert len(kept) == len(pruned) == 0
    assert n_avoid > 5 and "not logged" not in b["note"]


def test_thousands_of_candidates_are_thinned(sim2, tmp_path):
    scen, result = sim2
    rng = np.random.default_rng(0)
    offsets, n = [0], 0
    for g in range(result.dec_t.size):
        n += 5000 if result.dec_avoid[g] else 0
        offsets.append(n)
    heavy = dataclasses.replace(
        result, dec_cand_offsets=np.array(offsets), dec_cand_points=rng.normal(size=(n, 3)),
        dec_cand_kept=rng.random(n) > 0.1)  # 10 % pruned
    info = rp.write_replay(heavy, tmp_path / "heavy.html", lidar=scen.params.sensor)
    assert info.size_bytes < 15e6
    b = rp.build_replay(heavy, lidar=scen.params.sensor)
    for f in range(info.n_frames):
        kept = _frame_trace(b, f, "candidates kept")["x"]
        pruned = _frame_trace(b, f, "candidates pruned")["x"]
        assert len(kept) + len(pruned) <= rp.MAX_CANDIDATES and len(pruned) <= 200
    kept, pruned = rp.decimate_candidates(heavy.dec_cand_points[:5000],
                                          heavy.dec_cand_kept[:5000])
    n_pruned = int((~heavy.dec_cand_kept[:5000]).sum())
    assert len(pruned) == len(heavy.dec_cand_points[:5000][~heavy.dec_cand_kept[:5000]][
        :: int(np.ceil(n_pruned / 200))])
    assert len(kept) + len(pruned) <= 400 and len(kept) >= 200


def test_logged_candidates_are_drawn(sim2, built):
    """The run's own candidates (logged by the loop): the drawn ones are logged ones with
    their verdicts, and the aiming point is a kept one."""
    _, result = sim2
    assert len(result.dec_cand_points) > 0 and "Candidates: those the run logged" in built["note"]
    ticks = rp.replay_ticks(result)
    seen = 0
    for f, k in enumerate(ticks):
        g = int(np.searchsorted(result.dec_t, result.t[k] + 1e-9)) - 1
        if g < 0 or not result.dec_avoid[g] or result.dec_fallback[g]:
            continue
        pts, kept = rp.decision_candidates(result, g)
        drawn_kept = _pts(_frame_trace(built, f, "candidates kept"))
        drawn_pruned = _pts(_frame_trace(built, f, "candidates pruned"))
        for drawn, flag in ((drawn_kept, True), (drawn_pruned, False)):
            logged = np.round(pts[kept == flag] * UP, 2)
            assert all(np.any(np.all(np.isclose(logged, p, atol=1e-9), axis=1)) for p in drawn)
        aim = np.round(result.dec_aiming[g] * UP, 2)
        assert np.any(np.all(np.isclose(drawn_kept, aim, atol=1e-9), axis=1))
        seen += 1
    assert seen > 5


def test_runs_without_candidates_and_rejects_bad_offsets(sim2, tmp_path):
    scen, result = sim2
    bare = dataclasses.replace(result, dec_cand_offsets=np.zeros(0, dtype=int),
                               dec_cand_index=np.zeros(0, dtype=int),
                               dec_cand_points=np.zeros((0, 3)),
                               dec_cand_kept=np.zeros(0, dtype=bool))
    assert "Candidates were not logged" in rp.build_replay(bare, lidar=scen.params.sensor)["note"]
    # a file written before the fields existed loads with them empty
    path = result.save(tmp_path / "r.npz")
    with np.load(path) as d:
        old = {k: d[k] for k in d.files if not k.startswith("dec_cand")}
    np.savez_compressed(tmp_path / "old.npz", **old)
    assert RunResult.load(tmp_path / "old.npz").dec_cand_kept.size == 0
    bad = dataclasses.replace(_with_candidates(result), dec_cand_offsets=np.array([0, 3]))
    with pytest.raises(ValueError, match="do not fit"):
        rp.decision_candidates(bad, 0)


# -------------------------------------------------------------------- page
def test_page_is_self_contained(sim2, tmp_path):
    pytest.importorskip("plotly")
    scen, result = sim2
    odd = dataclasses.replace(result, scenario="x</script>y")  # lands in the figure's titles
    info = rp.write_replay(odd, tmp_path / "r.html", lidar=scen.params.sensor,
                           frame_rate_hz=5.0, title="a </script> title")
    html = info.path.read_text(encoding="utf-8")
    assert info.size_bytes == info.path.stat().st_size < 15e6
    assert info.n_frames == 36 and info.n_traces == 22
    assert re.search(r"plotly\.js [^\n]*v\d", html)  # the bundle is inlined
    # the legends are HTML rows (plotly's own is off), one per listed trace, with its index
    assert info.path and '<div id="legend">' in html
    b = rp.build_replay(odd, lidar=scen.params.sensor, frame_rate_hz=5.0)
    assert b["figure"]["layout"]["showlegend"] is False
    rows = {r["label"]: r for r in b["legend"]}
    for label in ("obstacles", "candidates kept", "candidates pruned", "aiming point",
                  "obstacle 1", "safety margin 2 m", "min separation"):
        i = rows[label]["traces"][0]
        assert b["names"][i] == label and f'data-traces="{i}"' in html
    assert "now" not in rows and rows["obstacle 1"]["group"] == "separation plot"
    bundle, name = rp.plotly_bundle()
    assert bundle in html and ("partial" in name) == rp.PLOTLY_GL3D_BUNDLE.is_file()
    assert not re.search(r"<script[^>]+src=|<link[^>]+href=", html)  # nothing to fetch
    # hook, bundle, figure (JSON), replay: no name ended a block
    assert html.count("</script>") == 4
    assert "a &lt;/script&gt; title" in html and 'id="replay-status"' in html


def test_plotly_accepts_the_figure(sim2):
    go = pytest.importorskip("plotly.graph_objects")
    scen, result = sim2
    b = rp.build_replay(result, lidar=scen.params.sensor, frame_rate_hz=1.0)
    fig = go.Figure(b["figure"])  # validates every property name and value
    assert len(fig.frames) == 8 and len(fig.data) == 22


def test_view_command_writes_the_page(sim2, tmp_path):
    pytest.importorskip("plotly")
    from tubeavoid.cli_view import view

    _, result = sim2
    npz = result.save(tmp_path / "run.npz")
    res = CliRunner().invoke(view, [str(npz), "--frame-rate", "2"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "run.html").stat().st_size > 1.5e6  # plotly.js inlined
    assert "15 frames" in res.output and "regenerated scans match" in res.output
    missing = CliRunner().invoke(view, [str(tmp_path / "nope.npz")])
    assert missing.exit_code == 2 and "no run file" in missing.output


def test_index_page_links_in_order(tmp_path):
    page = rp.write_index_html(tmp_path / "index.html", "Reproduction <1>", [
        ("Replays", "sim2 / tube", "replays/sim2-tube.html"),
        ("Figures", "separation", "figures/sim2 separation.png"),
        ("Replays", "sim1 & tube", "replays/sim1-tube.html#frame=3"),
    ]).read_text()
    hrefs = re.findall(r'href="([^"]+)"', page)
    assert hrefs == ["replays/sim2-tube.html", "replays/sim1-tube.html#frame=3",
                     "figures/sim2%20separation.png"]
    assert page.index("<h2>Replays</h2>") < page.index("<h2>Figures</h2>")
    assert "Reproduction &lt;1&gt;" in page and "sim1 &amp; tube" in page
