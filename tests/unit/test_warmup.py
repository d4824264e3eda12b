"""The warm-up compiles (or loads) the kernels a law's pipeline uses."""

from __future__ import annotations

import dataclasses

import numpy as np

from tubeavoid.warmup import start_warmup, warm_kernels


def test_warm_kernels_reaches_the_guidance_and_pipeline_kernels():
    from tubeavoid.guidance import selection
    from tubeavoid.perception import bounding, clustering
    from tubeavoid.tracking import association, structure
    from tubeavoid.vehicle import model

    seconds = warm_kernels(("tube", "cone", "none"))
    assert np.isfinite(seconds) and seconds > 0.0
    # The compiled entry points each got a signature of a real flight's types.
    for dispatcher in (selection._ranked_first_pass, selection._evaluate,
                       clustering._single_linkage, bounding._label_order,
                       structure._depth_image, structure._free_count,
                       association._within_reach_kernel, association._nearest_surface,
                       association._rows_by_owner, model._block):
        assert dispatcher.signatures, dispatcher.py_func.__name__


def test_prepare_kernels_on_a_filled_cache_starts_no_process(monkeypatch):
    from tubeavoid import warmup

    warmup.warm_front_kernels()  # compiled or loaded: from here on nothing is new
    started = []
    monkeypatch.setattr(warmup, "start_warmup", lambda *a, **k: started.append(a))
    assert warmup.prepare_kernels(("tube",)) is False
    assert started == []


def test_start_warmup_runs_to_completion_in_a_second_process():
    proc = start_warmup(("tube",))
    assert proc is not None and proc.daemon
    proc.join(timeout=300)
    assert proc.exitcode == 0


def _front_signatures() -> dict[str, tuple]:
    import importlib

    from tubeavoid.warmup import _FRONT_MODULES

    out = {}
    for name in _FRONT_MODULES:
        for attr, obj in vars(importlib.import_module(name)).items():
            if hasattr(obj, "signatures") and hasattr(obj, "stats"):
                out[f"{name}.{attr}"] = tuple(obj.signatures)
    return out


def test_front_kernels_are_the_types_a_flight_uses():
    from tubeavoid.scenario import load_scenario
    from tubeavoid.sim import simulate
    from tubeavoid.warmup import warm_front_kernels

    first = warm_front_kernels()
    before = _front_signatures()
    # The LiDAR cast, ground, clustering, the fits and the vehicle block each
    # got a signature...
    for key in ("tubeavoid.world.lidar._cast_block", "tubeavoid.perception.clustering."
                "_single_linkage", "tubeavoid.perception.bounding._label_order",
                "tubeavoid.vehicle.model._block"):
        assert before[key], key
    # ...and a second call compiles nothing (the first made or loaded them),
    # so it reports no compilation and calls no first-run notice.
    assert first >= 0
    calls = []
    assert warm_front_kernels(on_compile=lambda: calls.append(1)) == 0
    assert calls == []
    # A flight (Sim II, tube, 3 s) needs no other signature of them: the
    # warm-up compiled exactly a flight's argument types.
    scen = dataclasses.replace(load_scenario("sim2"), duration_s=3.0)
    simulate(scen, "tube")
    after = _front_signatures()
    grown = {k: after[k] for k in before if after[k] != before[k] and before[k]}
    assert not grown, grown


def test_a_cached_first_kernel_stops_the_front_warm_up_when_asked():
    import subprocess
    import sys

    from tubeavoid.warmup import warm_front_kernels

    warm_front_kernels(vehicle=False)  # the cache on disk now holds them
    probe = (
        "from tubeavoid.warmup import warm_front_kernels\n"
        "from tubeavoid.perception import clustering\n"
        "n = warm_front_kernels(stop_if_cached=True)\n"
        "print(n, len(clustering._single_linkage.signatures))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, timeout=300).stdout.split()
    # The LiDAR's kernel came from the cache, so nothing else was loaded.
    assert out == ["0", "0"]
