"""The onboard pipeline is one straight path: light imports, the behaviour of the
reference code, one source per parameter, and a strict input contract."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import tubeavoid
from tubeavoid.avoider import Avoider
from tubeavoid.guidance.registry import ALGORITHMS, REGISTRY, get_law
from tubeavoid.params import AllParams, ControllerParams
from tubeavoid.scenario import load_scenario, scenario_from_dict
from tubeavoid.sim import simulate
from tubeavoid.world.lidar import lidar_scan

DATA = Path(__file__).parents[1] / "data"
sys.path.insert(0, str(DATA))
from make_reference_summaries import reference_runs, summary_without_wall  # noqa: E402

PIPELINE_MODULES = {
    "tubeavoid",
    "tubeavoid.avoider",
    "tubeavoid.params",
    "tubeavoid.types",
}
PIPELINE_PACKAGES = ("tubeavoid.guidance", "tubeavoid.perception", "tubeavoid.tracking")


def test_importing_the_avoider_loads_only_the_pipeline():
    code = (
        "import sys, tubeavoid.avoider; print('\\n'.join(sorted(m for m in sys.modules if "
        "m.startswith(('tubeavoid', 'matplotlib', 'click', 'tqdm', 'dask')))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(out.stdout.split())
    foreign = {
        m for m in loaded
        if m not in PIPELINE_MODULES and not m.startswith(PIPELINE_PACKAGES)
    }  # fmt: skip
    assert foreign == set()
    assert {"tubeavoid.perception.pipeline", "tubeavoid.tracking.manager",
            "tubeavoid.guidance.registry"} <= loaded  # fmt: skip


@pytest.mark.parametrize("key,scenario,algorithm,seed", reference_runs(), ids=lambda v: str(v)[:20])
def test_runs_match_the_committed_reference_summaries(key, scenario, algorithm, seed):
    """Summaries recorded by tests/data/make_reference_summaries.py (its
    docstring gives their history): every event, separation, track and CL case
    must be the same."""
    reference = json.loads((DATA / "reference_summaries.json").read_text())[key]
    summary = summary_without_wall(simulate(scenario, algorithm, seed=seed).summary())
    assert summary == reference


def test_cruise_speed_from_python_or_toml_flies_the_same_run(tmp_path):
    packaged = Path(tubeavoid.__file__).parent / "scenarios" / "sim1.toml"
    toml = packaged.read_text() + "\n[control]\ncruise_speed_mps = 5.0\n"
    path = tmp_path / "fast.toml"
    path.write_text(toml)
    from_file = load_scenario(str(path))
    base = load_scenario("sim1")
    in_python = dataclasses.replace(
        base, params=AllParams(control=ControllerParams(cruise_speed_mps=5.0))
    )
    assert from_file.params == in_python.params
    assert in_python.params.guidance_speed_mps == 5.0
    a, b = simulate(from_file, "tube"), simulate(in_python, "tube")
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.dec_aiming, b.dec_aiming)
    assert summary_without_wall(a.summary()) == summary_without_wall(b.summary())
    # and the faster cruise is really flown: the goal comes earlier than at 3.4 m/s
    slow = simulate(base, "tube")
    assert a.goal_time_s < slow.goal_time_s - 1.0


def _sim1_scans(algorithm: str):
    scen = load_scenario("sim1")
    result = simulate(scen, algorithm)
    every = scen.params.sim.sensor_every_ticks
    scans = []
    for k in range(0, result.t.size, every):
        pos = result.state[k, 0:3]
        scan = lidar_scan(pos, result.obstacle_centers[k], result.radii, scen.params.sensor,
                          time_s=float(result.t[k]))  # fmt: skip
        scans.append((float(result.t[k]), scan.points, pos, result.state[k, 3:6]))
    return scen, result, scans


def test_bad_calls_raise_and_leave_the_avoider_untouched():
    scen, result, scans = _sim1_scans("tube")
    clean = Avoider(scen.params, "tube")
    poked = Avoider(scen.params, "tube")
    goal = scen.goal
    bad_calls = [
        ("time_s", lambda t, p, x, v: (float("nan"), p, x, v)),
        ("time_s", lambda t, p, x, v: (float("inf"), p, x, v)),
        ("time_s", lambda t, p, x, v: (t - 0.1, p, x, v)),  # backwards
        ("points", lambda t, p, x, v: (t, np.zeros((5, 2)), x, v)),
        ("uav_position", lambda t, p, x, v: (t, p, np.array([np.nan, 0.0, 0.0]), v)),
    ]
    n_raised = 0
    for i, (t, pts, pos, vel) in enumerate(scans):
        # bad calls before the scan's good call: after it, the time is taken
        if i % 7 == 3:
            for name, make in bad_calls:
                args = make(t, pts, pos, vel)
                with pytest.raises(ValueError, match=name):
                    poked.step(*args, goal)
                n_raised += 1
        a = clean.step(t, pts, pos, vel, goal)
        b = poked.step(t, pts, pos, vel, goal)
        np.testing.assert_array_equal(a.setpoint, b.setpoint)
        np.testing.assert_array_equal(a.setpoint, result.desired[int(round(t / 0.005))])
        assert a.track_ids == b.track_ids
    assert n_raised >= 5 * 20
    assert int(result.dec_avoid.sum()) > 0


def test_inf_first_time_is_rejected_and_equal_time_too():
    avoider = Avoider()
    args = (np.zeros((0, 3)), np.zeros(3), np.zeros(3), np.array([30.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="time_s"):
        avoider.step(float("inf"), *args)
    avoider.step(0.0, *args)
    with pytest.raises(ValueError, match="time_s must increase"):
        avoider.step(0.0, *args)


def test_nan_rows_are_dropped_and_counted():
    """A sensor's NaN "no return" rows change nothing but the count."""
    scen, result, scans = _sim1_scans("tube")
    plain, holed = Avoider(scen.params), Avoider(scen.params)
    rng = np.random.default_rng(3)
    for t, pts, pos, vel in scans:
        nan_rows = np.full((int(rng.integers(0, 50)), 3), np.nan)
        nan_rows[::2, 1] = 4.0  # partly finite rows are dropped too
        mixed = np.vstack([nan_rows, pts, nan_rows])
        a = plain.step(t, pts, pos, vel, scen.goal)
        b = holed.step(t, mixed, pos, vel, scen.goal)
        assert b.n_dropped_points == 2 * len(nan_rows) and a.n_dropped_points == 0
        np.testing.assert_array_equal(a.setpoint, b.setpoint)


def test_reset_starts_over():
    scen, _, scans = _sim1_scans("tube")
    avoider = Avoider(scen.params)
    first = [avoider.step(t, p, x, v, scen.goal) for t, p, x, v in scans[:100]]
    avoider.reset()
    again = [avoider.step(t, p, x, v, scen.goal) for t, p, x, v in scans[:100]]
    assert [o.track_ids for o in first] == [o.track_ids for o in again]
    assert any(o.track_ids for o in first)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.setpoint, b.setpoint)


def test_lost_scan_keeps_tracks_and_predicts_them():
    """points=None (no scan this period): tracks stay and are propagated by eq. (2)."""
    scen, _, scans = _sim1_scans("tube")
    avoider = Avoider(scen.params)
    out = None
    for t, p, x, v in scans[:100]:
        out = avoider.step(t, p, x, v, scen.goal)
    assert out.estimates, "a usable track by 5 s"
    t, _, x, v = scans[100]
    lost = avoider.step(t, None, x, v, scen.goal)
    assert not lost.observed and lost.tracks is out.tracks
    e0, e1 = out.estimates[0], lost.estimates[0]
    dt = t - out.tracks.time_s
    np.testing.assert_allclose(
        e1.position, e0.position + 0.05 * e0.velocity + 0.5 * 0.05**2 * e0.acceleration,
        atol=1e-12,
    )
    assert dt == pytest.approx(0.05)


def test_registry_is_the_one_list_of_algorithms():
    assert ALGORITHMS == tuple(REGISTRY) and {"tube", "cone", "none"} <= set(ALGORITHMS)
    for name in ALGORITHMS:
        law = get_law(name)
        assert law.name == name and law.summary
        assert law.params_group is None or hasattr(AllParams(), law.params_group)
        assert Avoider(algorithm=name).algorithm == name
    with pytest.raises(ValueError, match="one of tube, cone"):
        get_law("magic")
    # a scenario that disagrees with itself is refused before anything runs
    with pytest.raises(ValueError):
        scenario_from_dict({"name": "x", "duration_s": 1.0,
                            "uav": {"position": [0, 0, 0], "goal": [1, 0, 0]},
                            "sim": {"sensor_every_ticks": 5}})  # fmt: skip


def test_point_validation_drops_exactly_the_non_finite_rows():
    """The one-pass finite test of the scan (a finite sum) and its fallback:
    NaN, +inf and -inf rows dropped and counted; huge finite values whose sum
    overflows kept."""
    from tubeavoid.avoider import _points

    rng = np.random.default_rng(4)
    p = rng.normal(size=(500, 3))
    p[[3, 40, 41], [0, 2, 1]] = [np.nan, np.inf, -np.inf]
    kept, n_bad = _points(p)
    assert n_bad == 3 and kept.shape == (497, 3) and np.all(np.isfinite(kept))
    huge = np.full((4, 3), 1e308)
    kept, n_bad = _points(huge)
    assert n_bad == 0 and kept.shape == (4, 3)
    kept, n_bad = _points(rng.normal(size=(50, 3)))
    assert n_bad == 0 and kept.shape == (50, 3)
