"""The warm-up compiles (or loads) the kernels a law's pipeline uses."""

from __future__ import annotations

import numpy as np

from tubeavoid.warmup import start_warmup, warm_kernels


def test_warm_kernels_reaches_the_guidance_and_pipeline_kernels():
    from tubeavoid.guidance import selection
    from tubeavoid.perception import bounding, clustering
    from tubeavoid.tracking import structure
    from tubeavoid.vehicle import model

    seconds = warm_kernels(("tube", "cone", "none"))
    assert np.isfinite(seconds) and seconds > 0.0
    # The compiled entry points each got a signature of a real flight's types.
    for dispatcher in (selection._ranked_first_pass, selection._evaluate,
                       clustering._single_linkage, bounding._label_order,
                       structure._depth_image, structure._free_count,
                       model._block):
        assert dispatcher.signatures, dispatcher.py_func.__name__


def test_start_warmup_runs_to_completion_in_a_second_process():
    proc = start_warmup(("tube",))
    assert proc is not None and proc.daemon
    proc.join(timeout=300)
    assert proc.exitcode == 0
