"""The replay's figure: geometry of what each frame draws, decimation, candidates, the page."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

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


# ------------------------------------------------------------ static world
# The browser test's street (tests/data), on a 3 degree slope rising to the east.
STREET = (
    (Path(__file__).parents[1] / "data" / "street.toml").read_text(encoding="utf-8")
    .replace("duration_s = 2.0\n", "duration_s = 3.0\n")
    .replace("ground_z_m = 4.0\n",
             "ground_z_m = 4.0\nground_slope_deg = 3.0\nground_slope_azimuth_deg = 90.0\n")
)
STATIC_NAMES = ("ground", "poles (cylinders)", "walls, buildings (boxes)")


@pytest.fixture(scope="module")
def street(tmp_path_factory) -> tuple:
    """A noise-free run among statics, with every scan the loop's LiDAR returned."""
    from tubeavoid.sim import loop

    path = tmp_path_factory.mktemp("street") / "street.toml"
    path.write_text(STREET, encoding="utf-8")
    scen = load_scenario(str(path))
    seen = []

    def recording(*args, **kwargs):
        scan = lidar_scan(*args, **kwargs)
        seen.append(scan)
        return scan

    lidar_scan = loop.lidar_scan
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(loop, "lidar_scan", recording)
        result = simulate(scen, "none")
    return scen, result, seen


@pytest.fixture(scope="module")
def street_built(street) -> dict:
    _, result, _ = street
    return rp.build_replay(result)  # sensor and statics found from the run's source


def _ned(d: dict) -> np.ndarray:
    return _pts(d) * UP


def test_regenerated_scans_with_statics_are_the_loop_scans(street):
    scen, result, seen = street
    assert len(seen) == result.scan_t.size > 20
    idx = np.arange(result.scan_t.size)
    scans, matching, hits = rp.regenerate_scans(result, idx, scen.params.sensor, scen.statics,
                                                return_hits=True)
    assert matching == result.scan_t.size
    for s, scan in enumerate(seen):  # exactly what the vehicle saw: points and hit codes
        assert np.array_equal(scans[s], scan.points) and np.array_equal(hits[s], scan.hit_index)
    codes = np.concatenate(list(hits.values()))
    # ground, then statics[j] -> -(3 + j): the pole, the wall; and the sphere
    assert set(codes.tolist()) == {-2, -4, -5, 0}
    # without the statics the ground returns are missing and the wall hides nothing
    flat, m0 = rp.regenerate_scans(result, idx, scen.params.sensor)
    assert m0 == 0
    hidden = [s for s in idx if len(flat[s]) > result.scan_points_per_obstacle[s, 0]]
    assert len(hidden) > 10  # sphere points behind the wall, occluded in the run


def test_scenario_statics_found_only_when_they_fit_the_log(street, sim2):
    scen, result, _ = street
    assert rp.scenario_statics(result) == scen.statics
    assert rp.scenario_statics(sim2[1]) == ()  # no static world: nothing to look up
    other = dataclasses.replace(result, meta={**result.meta, "source": "packaged:sim2"})
    assert rp.scenario_statics(other) is None  # sim2 has no statics: not the run's world
    b = rp.build_replay(other, lidar=scen.params.sensor)
    assert not set(STATIC_NAMES) & set(b["names"]) and "was not found" in b["note"]


def test_cylinder_and_box_meshes():
    from tubeavoid.world import Box, Cylinder

    cyl = Cylinder((3.0, -2.0, 5.0), 0.4, 7.0)
    v, f = rp.cylinder_mesh(cyl, 12)
    assert v.shape == (26, 3) and f.shape == (48, 3) and f.max() == 25
    np.testing.assert_allclose(np.hypot(v[:24, 0] - 3.0, v[:24, 1] + 2.0), 0.4, atol=1e-12)
    np.testing.assert_allclose(v[:12, 2], 5.0)  # bottom ring on the base
    np.testing.assert_allclose(v[12:24, 2], -2.0)  # top ring 7 m up
    np.testing.assert_allclose(v[24:], [[3.0, -2.0, 5.0], [3.0, -2.0, -2.0]])  # cap centres
    np.testing.assert_allclose(cyl.signed_distance(v), 0.0, atol=1e-12)  # all on the surface
    box = Box((1.0, 2.0, -3.0), (4.0, 1.0, 6.0), 30.0)
    v, f = rp.box_mesh(box)
    c, s = np.cos(np.radians(30.0)), np.sin(np.radians(30.0))
    corners = np.array([[1.0 + c * x - s * y, 2.0 + s * x + c * y, -3.0 + z]
                        for x in (-2, 2) for y in (-0.5, 0.5) for z in (-3, 3)])
    np.testing.assert_allclose(np.sort(v, axis=0), np.sort(corners, axis=0), atol=1e-12)
    assert {tuple(np.round(p, 9)) for p in v} == {tuple(np.round(p, 9)) for p in corners}
    # both closed meshes: every edge used once in each direction
    for faces in (f, rp.cylinder_mesh(cyl, 12)[1]):
        edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        fwd = {tuple(e) for e in edges.tolist()}
        assert len(fwd) == len(edges) and all((j, i) in fwd for i, j in fwd)


def test_ground_polygon_on_the_plane_and_inside_the_box():
    from tubeavoid.world import GroundPlane

    lo, hi = np.array([-5.0, -10.0, -6.0]), np.array([35.0, 10.0, 6.0])
    flat = rp.ground_polygon(GroundPlane(4.0), lo, hi)  # the box's floor rectangle at z = 4
    np.testing.assert_allclose(flat, [[-5, -10, 4], [35, -10, 4], [35, 10, 4], [-5, 10, 4]])
    steep = GroundPlane(4.0, 20.0, 0.0)  # rises to the north: z = 4 - 0.364 x
    poly = rp.ground_polygon(steep, lo, hi)
    np.testing.assert_allclose(steep.signed_distance(poly), 0.0, atol=1e-9)
    assert np.all(poly >= lo - 1e-9) and np.all(poly <= hi + 1e-9)
    # cut where the plane leaves the box: z = 6 at x = -5.5 (outside), z = -6 at x = 27.5
    assert poly[:, 0].min() == pytest.approx(-5.0) and poly[:, 0].max() == pytest.approx(
        10.0 / np.tan(np.radians(20.0)))
    assert len(rp.ground_polygon(GroundPlane(50.0), lo, hi)) == 0  # below the box


def test_static_traces_drawn_once_in_the_box(street, street_built):
    scen, result, _ = street
    b = street_built
    fig, names = b["figure"], b["names"]
    ground, cyl, box = scen.statics
    for name in STATIC_NAMES:  # static, one mesh each, with a legend row
        i = names.index(name)
        assert fig["data"][i]["type"] == "mesh3d" and i not in b["animated"]
        assert [r["traces"] for r in b["legend"] if r["label"] == name] == [[i]]
    # 19 + 1 per obstacle as without statics, the three meshes, two more point
    # traces and the separation curve to the static world
    assert len(names) == 19 + len(result.radii) + len(STATIC_NAMES) + 2 + 1
    i = names.index("static world")
    d = fig["data"][i]
    assert d["type"] == "scatter" and i not in b["animated"]
    # the curve is the logged separation to the statics (subsampled, rounded to
    # the cm as every coordinate of the page), its minimum kept
    t = np.asarray(d["x"], dtype=float)  # 0.01 s, the ticks 0.005 s: the two around
    k = np.clip(np.floor(t / result.dt).astype(int)[:, None] + np.arange(-1, 3), 0,
                result.static_separation.size - 1)
    err = np.abs(result.static_separation[k] - np.asarray(d["y"], dtype=float)[:, None])
    assert err.min(axis=1).max() <= 0.005 + 1e-9
    assert min(d["y"]) == pytest.approx(float(result.static_separation.min()), abs=0.005 + 1e-9)
    scene = fig["layout"]["scene"]
    lo = np.array([scene["xaxis"]["range"][0], scene["yaxis"]["range"][1],
                   scene["zaxis"]["range"][0]])
    hi = np.array([scene["xaxis"]["range"][1], scene["yaxis"]["range"][0],
                   scene["zaxis"]["range"][1]])
    # the ground: the plane's polygon inside the box, tilted by the slope (rises east)
    g = _ned(fig["data"][names.index("ground")])
    assert len(g) >= 3
    np.testing.assert_allclose(ground.signed_distance(g), 0.0, atol=0.01)
    p = g * UP
    assert np.all(p >= lo - 0.01) and np.all(p <= hi + 0.01)
    east = g[:, 1]
    assert np.ptp(g[:, 2]) > 0.1 and np.corrcoef(east, g[:, 2])[0, 1] < -0.99
    # the box frames the flight and the ground below it, not the infinite plane
    alt = -result.position[:, 2]
    assert lo[2] < alt.min() and alt.max() < hi[2]
    under = ground.height_at(result.position[:, 0], result.position[:, 1])
    assert lo[2] <= -under.max() and -under.max() - lo[2] <= 1.0 + 1e-9
    # horizontally: the path and goal, and what of the statics lies within sensor range of it
    path_lo = np.minimum(result.position.min(axis=0), result.goal) * UP
    path_hi = np.maximum(result.position.max(axis=0), result.goal) * UP
    reach = result.sensor_range_m + 1.0
    assert np.all(lo[:2] <= path_lo[:2] - 1.0) and np.all(hi[:2] >= path_hi[:2] + 1.0)
    assert np.all(lo[:2] >= path_lo[:2] - reach) and np.all(hi[:2] <= path_hi[:2] + reach)
    assert lo[1] <= box.corners_xy()[:, 1].min() - 1.0 + 1e-9  # the wall's far (west) end
    v = _ned(fig["data"][names.index("poles (cylinders)")])
    assert len(v) == 2 * rp.CYLINDER_SIDES + 2
    np.testing.assert_allclose(cyl.signed_distance(v), 0.0, atol=0.01)  # 1 cm rounding
    v = _ned(fig["data"][names.index("walls, buildings (boxes)")])
    np.testing.assert_allclose(v, rp.box_mesh(box)[0], atol=0.005)


def test_scene_box_is_not_widened_by_the_ground(street, sim2):
    from tubeavoid.world import GroundPlane

    for result in (street[1], sim2[1]):
        ticks = rp.replay_ticks(result)
        shown = rp.shown_obstacles(result)
        lo0, hi0 = rp._scene_box(result, shown, ticks)
        lo, hi = rp._scene_box(result, shown, ticks, (GroundPlane(5000.0),))
        assert np.array_equal(lo, lo0) and np.array_equal(hi, hi0)  # beyond the sensor range
        near = GroundPlane(6.0)
        lo, hi = rp._scene_box(result, shown, ticks, (near,))
        assert np.array_equal(lo[:2], lo0[:2]) and np.array_equal(hi[:2], hi0[:2])
        assert hi[2] == pytest.approx(max(hi0[2], 7.0))  # NED: down to the ground + 1 m


def test_street_frames_split_the_points_by_what_they_hit(street, street_built):
    scen, result, seen = street
    b = street_built
    ground, cyl, box = scen.statics
    assert b["scans_matching"] == b["scans_checked"] > 20
    ticks = rp.replay_ticks(result)
    for f in (0, len(ticks) // 2, len(ticks) - 1):
        k = ticks[f]
        s = int(np.searchsorted(result.scan_t, result.t[k] + 1e-9)) - 1
        hit = seen[s].hit_index
        sph = _ned(_frame_trace(b, f, "LiDAR points: spheres"))
        st = _ned(_frame_trace(b, f, "LiDAR points: structure"))
        gr = _ned(_frame_trace(b, f, "LiDAR points: ground"))
        assert len(sph) + len(st) + len(gr) <= rp.MAX_SCAN_POINTS
        assert 0 < len(gr) <= rp.MAX_SCAN_POINTS // 3 and len(st) <= rp.MAX_SCAN_POINTS // 3
        # every k-th point of each group in ray order, the spheres in the budget left
        pts = seen[s].points
        for got, group, cap in ((gr, hit == -2, 100), (st, hit <= -3, 100),
                                (sph, hit >= 0, 300 - len(gr) - len(st))):
            np.testing.assert_allclose(got, rp.decimate_points(pts[group], cap), atol=0.005)
        np.testing.assert_allclose(ground.signed_distance(gr), 0.0, atol=0.01)
        if len(st):
            d = np.minimum(np.abs(cyl.signed_distance(st)), np.abs(box.signed_distance(st)))
            assert d.max() < 0.01
        if len(sph):
            c = result.obstacle_centers[k, 0]
            np.testing.assert_allclose(np.linalg.norm(sph - c, axis=1), 1.5, atol=0.01)


def test_without_statics_the_figure_is_unchanged(sim2, built):
    scen, result = sim2
    assert built["names"] == (
        "path (whole run)", "obstacle centre paths", "goal", "flown path", "vehicle",
        "obstacles", RS, "track estimates", "LiDAR points (scan)", "candidates kept",
        "candidates pruned", "aiming point", "obstacle 1", "obstacle 2", "obstacle 3",
        "safety margin 2 m", "body radius 0.4 m", "detected", "estimate used",
        "min separation", "avoidance / goal / collision", "now")
    again = rp.build_replay(result, lidar=scen.params.sensor, statics=())
    assert again["figure"] == built["figure"] and again["legend"] == built["legend"]
    assert "Static world" not in built["note"]


def test_plotly_accepts_the_street_figure(street):
    go = pytest.importorskip("plotly.graph_objects")
    _, result, _ = street
    b = rp.build_replay(result, frame_rate_hz=2.0)
    fig = go.Figure(b["figure"])
    assert len(fig.data) == len(b["names"]) == 26


def test_split_scan_points_budgets():
    pts = np.arange(3000.0).reshape(1000, 3)
    hit = np.repeat([-2, -4, 0, -1], [700, 250, 40, 10])  # ground, a static, a sphere, clutter
    sph, st, gr = rp.split_scan_points(pts, hit, 300)
    assert len(gr) == 100 and len(st) == 84 and len(sph) == 40  # 700/7, 250/3 rounded up
    assert np.array_equal(gr[1], pts[7]) and np.array_equal(st[0], pts[700])
    sph, st, gr = rp.split_scan_points(pts, np.repeat([-2, 0], [50, 950]), 300)
    assert len(gr) == 50 and len(st) == 0 and len(sph) == 238  # ceil(950 / 250) = 4


def test_a_moving_box_replays_where_it_was_at_each_scan(tmp_path):
    # A lorry driving across: the run's statics are found (the separation is
    # to the moved box), the regenerated scans are the loop's, and the box is
    # drawn by its points only (no mesh at its t = 0 place).
    text = (Path(__file__).parents[2] / "benchmarks" / "lorry.toml").read_text()
    f = tmp_path / "lorry.toml"
    f.write_text(text.replace("duration_s = 25.0", "duration_s = 3.0"))
    scen = load_scenario(f)
    from tubeavoid.sim import loop

    lidar_scan = loop.lidar_scan
    seen = []

    def recording(*args, **kwargs):
        scan = lidar_scan(*args, **kwargs)
        seen.append(scan)
        return scan

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(loop, "lidar_scan", recording)
        result = simulate(scen, "none")
    assert rp.scenario_statics(result) == scen.statics
    idx = np.arange(result.scan_t.size)
    scans, matching, hits = rp.regenerate_scans(result, idx, scen.params.sensor, scen.statics,
                                                return_hits=True)
    assert matching == result.scan_t.size == len(seen)
    for s, scan in enumerate(seen):
        assert np.array_equal(scans[s], scan.points)
    # statics[1] (after the ground) has hit code -4; its front face (largest y
    # of its points) advances 4 m/s x 0.9 s between the scans at 2.0 and 2.9 s.
    front = [scans[s][hits[s] == -4][:, 1].max() for s in (40, 58)]
    assert front[1] - front[0] == pytest.approx(3.6, abs=0.1)
    b = rp.build_replay(result, lidar=scen.params.sensor)
    assert "walls, buildings (boxes)" not in b["names"] and "ground" in b["names"]
    # the 3-D box holds the lorry's points where it was at every scan (drawn,
    # not clipped): the lorry at t = 0 is beyond the sensor range of every
    # frame, so a box that ignored its motion would not hold any of them
    scene = b["figure"]["layout"]["scene"]
    lo, hi = (np.array([sorted(scene[a]["range"])[i] for a in ("xaxis", "yaxis", "zaxis")])
              for i in (0, 1))
    pts = np.vstack([scans[s][hits[s] == -4] for s in idx]) * UP
    assert len(pts) > 1000 and np.all((pts >= lo - 1e-6) & (pts <= hi + 1e-6))
