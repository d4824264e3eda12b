"""tube-safe's decision cost against the tube's, robust to a shared machine.

Run: ``python benchmarks/bench_guidance_ratio.py``. On the random encounters
of ``bench_guidance.py`` (1, 3 and 10 threatening obstacles, 40 each, the same
seed), each law's decision is timed in process CPU time, the least of 7 calls
per encounter (other load only adds time), and the median over the
encounters is printed with the ratio tube-safe / tube. Goal (issue 14): at
most 1.5 at 3 threats. Run it several times, and interleave two versions of
the code (``PYTHONPATH``) to compare them: between runs of the same code the
figures move by about 20 % on this 2-core machine.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_guidance import GOAL, random_encounter  # noqa: E402
from tubeavoid.guidance import TubeParams, tube_aiming_point  # noqa: E402
from tubeavoid.guidance.tube_safe import tube_safe_aiming_point  # noqa: E402

CALLS = 7


def least_cpu_ms(fn, cases, params) -> float:
    """Median over the cases of the least process CPU time of CALLS calls, ms."""
    per = []
    for r, v, obs in cases:
        fn(r, v, GOAL, obs, params=params)
        best = np.inf
        for _ in range(CALLS):
            t0 = time.process_time()
            fn(r, v, GOAL, obs, params=params)
            best = min(best, time.process_time() - t0)
        per.append(best)
    return 1e3 * float(np.median(per))


def main() -> None:
    rng = np.random.default_rng(20240611)  # bench_guidance's seed and draw order
    tp = TubeParams()
    for n in (1, 3, 10):
        cases = [random_encounter(n, rng) for _ in range(40)]
        tube = least_cpu_ms(tube_aiming_point, cases, tp)
        safe = least_cpu_ms(tube_safe_aiming_point, cases, tp)
        print(f"{n:2d} threats: tube {tube:.3f} ms  tube-safe {safe:.3f} ms  "
              f"ratio {safe / tube:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
