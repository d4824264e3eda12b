"""Replay size and speed: a Sim II replay's HTML size, write time, and open time in Chromium.

Flies the scenario (and prints what logging the candidates of each avoidance
decision costs the simulation: the same run with ``log_candidates=0``, best of
``--repeat``), writes its replay (printing which plotly.js bundle it inlines),
then opens it in headless Chromium
(DevTools pipe, software WebGL) and prints: the file size; the time from the
navigation to the page reporting ready (plot drawn, frames added, slider at
the first frame), cold (a fresh browser and profile each time) and warm (the
same browser again, plotly.js compiled code cached); the page's own marks
(plotly.js parsed, data parsed, first plot, first frame); and the mean time
of one frame step (slider move: 3-D redraw). The machine's load average and
the CPU time the browser used during each cold open are printed too: on a
shared machine the wall times scale with the CPU left over.

    nice -n 10 python benchmarks/bench_replay.py [--scenario sim2] [--algorithm tube]
                                                 [--repeat 3] [--screenshots docs/figures]

``--screenshots DIR`` also writes ``replay_<scenario>_min_separation.png``
(the frame nearest the run's minimum separation),
``replay_<scenario>_after.png`` (``--after`` s later) and
``replay_<scenario>_candidates.png`` (the last frame before the minimum
separation whose decision has logged candidates), 1400 x 800 pixels.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from tubeavoid.scenario import load_scenario
from tubeavoid.sim import simulate
from tubeavoid.viz.browser import Browser, chromium_path, file_url
from tubeavoid.viz.replay import plotly_bundle, write_replay

READY = "window.__replayStatus && window.__replayStatus.ready"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="sim2")
    ap.add_argument("--algorithm", default="tube")
    ap.add_argument("--repeat", type=int, default=3, help="cold and warm opens each")
    ap.add_argument("--keep", default=None, help="write the replay to this file (kept)")
    ap.add_argument("--screenshots", default=None, help="folder for the two screenshots")
    ap.add_argument("--after", type=float, default=2.0,
                    help="the second screenshot: seconds after the minimum separation")
    args = ap.parse_args()

    scen = load_scenario(args.scenario)
    result = simulate(scen, args.algorithm)
    with_log, without = [], []
    for _ in range(args.repeat):
        for cap, out in ((None, with_log), (0, without)):
            t0 = time.perf_counter()
            simulate(scen, args.algorithm, log_candidates=cap)
            out.append(time.perf_counter() - t0)
    n_avoid = int(result.dec_avoid.sum())
    print(f"simulation {min(with_log):.3f} s with the candidate log, {min(without):.3f} s "
          f"without (best of {args.repeat}): {len(result.dec_cand_points)} candidates logged "
          f"over {n_avoid} avoidance decisions, {result.dec_cand_points.nbytes / 1e3:.0f} kB")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(args.keep) if args.keep else Path(tmp) / "replay.html"
        t0 = time.perf_counter()
        info = write_replay(result, path, lidar=scen.params.sensor)
        write_s = time.perf_counter() - t0
        print(f"{args.scenario}/{args.algorithm}: {result.t[-1]:.2f} s simulated, "
              f"{info.n_frames} frames, {info.n_traces} traces")
        bundle, bundle_name = plotly_bundle()
        print(f"replay: {info.size_bytes / 1e6:.2f} MB written in {write_s:.2f} s "
              f"({info.scans_matching}/{info.scans_checked} regenerated scans match the log); "
              f"{bundle_name}, {len(bundle) / 1e6:.2f} MB of it")
        if chromium_path() is None:
            print("no chromium on PATH: open times not measured")
            return
        url = file_url(path)
        cold, warm, marks, step_ms, cpu = [], [], [], [], []
        for _ in range(args.repeat):
            load = os.getloadavg()[0]
            with Browser(1400, 800) as b:
                c0 = b.cpu_seconds()
                cold.append((b.open(url, READY, timeout=120), load))
                c1 = b.cpu_seconds()
                if c0 is not None and c1 is not None:
                    cpu.append(c1 - c0)
                marks.append(json.loads(b.evaluate("JSON.stringify(window.__replayStatus.marks)")))
                for _ in range(args.repeat):
                    warm.append((b.open(url, READY, timeout=120), os.getloadavg()[0]))
                t1 = time.perf_counter()
                n = min(20, info.n_frames - 1)
                for f in range(1, n + 1):
                    b.evaluate(f"window.replay.goTo({f})")
                step_ms.append((time.perf_counter() - t1) / n * 1e3)
        if args.screenshots:
            _screenshots(result, info, url, Path(args.screenshots), args.scenario, args.after)
    for label, runs in (("cold", cold), ("warm", warm)):
        secs = [s for s, _ in runs]
        loads = ", ".join(f"{s:.2f} s (load {ld:.1f})" for s, ld in runs)
        print(f"open {label}: median {statistics.median(secs):.2f} s, "
              f"min {min(secs):.2f} s: {loads}")
    if cpu:
        print("CPU time of the browser's processes during a cold open (user + system, all "
              f"processes): median {statistics.median(cpu):.2f} s: "
              + ", ".join(f"{c:.2f}" for c in cpu))
    m = marks[-1]
    print("page marks of the last cold open, ms after navigation start: "
          + ", ".join(f"{k} {int(v)}" for k, v in m.items()))
    print(f"frame step (slider move, 3-D redraw): {statistics.median(step_ms):.0f} ms median")


def _screenshots(result, info, url: str, folder: Path, name: str, after_s: float) -> None:
    import numpy as np

    summary = result.summary()
    t_min = min(summary["obstacles"], key=lambda o: o["min_separation_m"])["min_separation_time_s"]
    times = info.frame_times
    # the last frame before the minimum separation whose decision drew logged candidates
    dec = np.searchsorted(result.dec_t, times + 1e-9) - 1
    sizes = np.diff(result.dec_cand_offsets) if result.dec_cand_offsets.size else None
    with_cand = [f for f, g in enumerate(dec)
                 if g >= 0 and times[f] <= t_min and sizes is not None and sizes[g] > 0]
    shots = [("min_separation", t_min), ("after", t_min + after_s)]
    if with_cand:
        shots.append(("candidates", float(times[with_cand[-1]])))
    folder.mkdir(parents=True, exist_ok=True)
    with Browser(1400, 800) as b:
        for label, t in shots:
            f = int(abs(times - t).argmin())
            b.open(f"{url}#frame={f}", READY, timeout=120)
            time.sleep(0.5)  # let WebGL finish the frame
            out = folder / f"replay_{name}_{label}.png"
            out.write_bytes(b.screenshot())
            print(f"screenshot {out}: frame {f}, t = {times[f]:.2f} s")


if __name__ == "__main__":
    main()
