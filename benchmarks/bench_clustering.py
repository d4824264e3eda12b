"""cluster_points against the library anchors of single linkage (issue 15).

Run: ``python benchmarks/bench_clustering.py`` (``--quick`` for sizes up to
10k; ``--sizes``/``--families`` to choose). The anchors are optional: install
them with ``pip install -e ".[bench]"`` (scikit-learn, open3d); an anchor that
is not installed, or whose import fails, is skipped with the reason printed.

Cloud families, cutoff 0.4 m (the paper's d_ct), at 2.5k, 5k, 10k, 20k, 40k
and 50k points:

* ``sim1-scan``, ``sim2-scan``: real returns of the project's LiDAR
  (``tubeavoid.world.lidar_scan``) on the packaged Sim I / Sim II obstacles,
  at the geometry of the last scan before contact of the vehicle flown
  straight to the goal (``simulate(..., "none", perception=False)``): the
  densest scans of the flights. The angular resolution is refined until the
  scan has at least N returns, then N of them are kept (uniform random subset).
* ``blobs``: 8 Gaussian blobs, sigma 0.8 m, centres uniform in a 40 m cube.
* ``uniform-40m``: uniform in a 40 m cube (sparse: mean 0.02-0.4 neighbours
  within the cutoff per point).
* ``uniform-10m``: uniform in a 10 m cube (mean 0.7-13 neighbours per point:
  across the percolation threshold, one giant component at the top sizes).

Anchors (each checked for the same partition as cluster_points before it is
timed; the table says whether it matched):

* ``scipy``: ``fcluster(linkage(pdist(X), "single"), cutoff, "distance")``,
  the definition (only up to 10k points: pdist is N^2 / 2 doubles);
* ``kdtree``: ``cKDTree.query_pairs(cutoff)`` + ``scipy.sparse.csgraph.
  connected_components`` (the issue's reference: cluster_points must never be
  slower than it);
* ``sklearn``: ``DBSCAN(eps=cutoff, min_samples=1)`` (neighbours at distance
  <= eps, i.e. single linkage);
* ``open3d``: ``PointCloud.cluster_dbscan(eps=cutoff, min_points=1)``.

The neighbour-list anchors hold every pair within the cutoff in memory; they
are skipped (``skip``) above 30 million pairs (close-range scans reach
hundreds of millions).

Then every scan of the Sim I and Sim II straight flights (default LiDAR) is
clustered: median, p99 and max per scan. Last, the numba compile cost: the
first call in a fresh process with an empty cache (cold) and with the cache
filled (cached), each in a subprocess.

Times are the best of repeated runs (ms), the figure least disturbed by other
load on the machine; the load average is printed at start and end. Growth
exponents are log(t(4N) / t(N)) / log 4 for each N with 4N in the run.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

from tubeavoid.perception import cluster_points
from tubeavoid.scenario import load_scenario
from tubeavoid.sim import simulate
from tubeavoid.world.lidar import lidar_scan

CUTOFF = 0.4
SIZES = (2_500, 5_000, 10_000, 20_000, 40_000, 50_000)
SCIPY_MAX_N = 10_000
PAIRS_MAX = 30_000_000


# --- anchors ---------------------------------------------------------------


def _scipy(p: np.ndarray) -> np.ndarray:
    return fcluster(linkage(pdist(p), "single"), t=CUTOFF, criterion="distance")


def _kdtree(p: np.ndarray) -> np.ndarray:
    pairs = cKDTree(p).query_pairs(CUTOFF, output_type="ndarray")
    n = p.shape[0]
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def _anchors() -> tuple[dict, dict]:
    """Available anchors (name -> fn) and the reason each missing one is missing."""
    found = {"scipy": _scipy, "kdtree": _kdtree}
    missing = {}
    try:
        from sklearn.cluster import DBSCAN

        found["sklearn"] = lambda p: DBSCAN(eps=CUTOFF, min_samples=1).fit(p).labels_
    except Exception as exc:  # noqa: BLE001 - optional anchor: any import failure skips it
        missing["sklearn"] = f"{type(exc).__name__}: {exc}"
    try:
        import open3d as o3d

        def _open3d(p: np.ndarray) -> np.ndarray:
            pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
            return np.asarray(pc.cluster_dbscan(eps=CUTOFF, min_points=1))

        found["open3d"] = _open3d
    except Exception as exc:  # noqa: BLE001
        missing["open3d"] = f"{type(exc).__name__}: {exc}"
    return found, missing


def same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal up to relabelling: the label pairs form a bijection."""
    a = np.unique(np.asarray(a), return_inverse=True)[1]
    b = np.unique(np.asarray(b), return_inverse=True)[1]
    n_pairs = np.unique(a.astype(np.int64) * (b.max() + 1) + b).size
    return n_pairs == a.max() + 1 == b.max() + 1


def best_ms(fn, budget_s: float = 0.4, max_repeat: int = 15) -> float:
    """Best of repeated timed calls (after one warm-up), ms."""
    fn()
    times = []
    t_end = time.perf_counter() + budget_s
    while len(times) < 3 or (time.perf_counter() < t_end and len(times) < max_repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * min(times)


# --- clouds ------------------------------------------------------------------


def contact_geometry(name: str):
    """Sensor position, obstacle centres and radii of the last scan before
    contact on the straight flight of a packaged scenario; also all its scans."""
    scen = load_scenario(name)
    run = simulate(scen, "none", perception=False)
    dt = run.t[1] - run.t[0]
    ticks = np.rint(run.scan_t / dt).astype(int)
    scans = [
        (run.state[k, :3], run.obstacle_centers[k], run.scan_t[s]) for s, k in enumerate(ticks)
    ]
    last = int(np.argmax(run.scan_n_points))
    return scen, run.radii, scans, last


def scan_cloud(geom, n: int, rng: np.random.Generator) -> np.ndarray:
    """n returns of the contact scan, the resolution refined to give at least n."""
    scen, radii, scans, last = geom
    origin, centers, t = scans[last]
    par = scen.params.sensor
    res = par.azimuth_resolution_deg
    while True:
        lp = dataclasses.replace(par, azimuth_resolution_deg=res, elevation_resolution_deg=res)
        pts = lidar_scan(origin, centers, radii, lp, t).points
        if pts.shape[0] >= n:
            break
        res /= 1.05 * math.sqrt(n / max(pts.shape[0], 1))
    return pts[np.sort(rng.choice(pts.shape[0], n, replace=False))]


def blobs(n: int, rng: np.random.Generator) -> np.ndarray:
    centres = rng.uniform(0.0, 40.0, (8, 3))
    return centres[rng.integers(0, 8, n)] + rng.normal(0.0, 0.8, (n, 3))


def family_clouds(families, sizes, rng):
    geoms = {}
    for fam in families:
        for n in sizes:
            if fam.endswith("-scan"):
                sim = fam.split("-")[0]
                if sim not in geoms:
                    geoms[sim] = contact_geometry(sim)
                yield fam, scan_cloud(geoms[sim], n, rng)
            elif fam == "blobs":
                yield fam, blobs(n, rng)
            elif fam.startswith("uniform-"):
                side = float(fam.split("-")[1].rstrip("m"))
                yield fam, rng.uniform(0.0, side, (n, 3))
            else:
                raise SystemExit(f"unknown family {fam!r}")


# --- tables ------------------------------------------------------------------


def family_table(families, sizes, anchors, rng) -> None:
    names = list(anchors)
    print(f"cluster_points vs anchors, cutoff {CUTOFF} m: best ms; 'x' = anchor / ours; "
          "'=' same partition, '!' different")  # fmt: skip
    head = f"{'family':>12} {'N':>6} {'pairs':>10} {'clusters':>8} {'ours':>8}"
    for a in names:
        head += f" {a:>17}"
    print(head)
    times: dict[tuple[str, str], dict[int, float]] = {}
    for fam, p in family_clouds(families, sizes, rng):
        n = p.shape[0]
        ours = cluster_points(p, CUTOFF)
        t_ours = best_ms(lambda p=p: cluster_points(p, CUTOFF))
        times.setdefault((fam, "ours"), {})[n] = t_ours
        tree = cKDTree(p)
        n_pairs = (tree.count_neighbors(tree, CUTOFF) - n) // 2
        row = f"{fam:>12} {n:6d} {n_pairs:10d} {ours.max() + 1:8d} {t_ours:8.2f}"
        for a in names:
            if (a == "scipy" and n > SCIPY_MAX_N) or (a != "scipy" and n_pairs > PAIRS_MAX):
                row += f" {'skip':>17}"
                continue
            fn = anchors[a]
            same = same_partition(fn(p), ours)
            t = best_ms(lambda p=p, fn=fn: fn(p), budget_s=0.2, max_repeat=5)
            times.setdefault((fam, a), {})[n] = t
            row += f" {t:8.2f} {t / t_ours:6.1f}x {'=' if same else '!'}"
        print(row, flush=True)
    print("\ngrowth exponent log(t(4N)/t(N))/log(4) per family (N -> 4N)")
    for (fam, a), tn in times.items():
        ex = [
            f"{n // 1000 if n % 1000 == 0 else n / 1000}k:{math.log(tn[4 * n] / tn[n], 4):.2f}"
            for n in sorted(tn)
            if 4 * n in tn
        ]
        if ex:
            print(f"{fam:>12} {a:>8}  " + "  ".join(ex))


def flight_table(rng) -> None:
    print("\nevery scan of the straight flights (default LiDAR), cluster_points ms per scan")
    print(f"{'flight':>8} {'scans':>6} {'max N':>7} {'median':>8} {'p99':>8} {'max':>8} "
          f"{'at max N':>9}")  # fmt: skip
    for sim in ("sim1", "sim2"):
        scen, radii, scans, last = contact_geometry(sim)
        clouds = [lidar_scan(o, c, radii, scen.params.sensor, t).points for o, c, t in scans]
        clouds = [c for c in clouds if c.shape[0] > 0]
        t = np.array([best_ms(lambda c=c: cluster_points(c, CUTOFF), 0.05, 5) for c in clouds])
        big = int(np.argmax([c.shape[0] for c in clouds]))
        print(f"{sim:>8} {len(clouds):6d} {clouds[big].shape[0]:7d} {np.median(t):8.3f} "
              f"{np.percentile(t, 99):8.3f} {t.max():8.3f} {t[big]:9.3f}")  # fmt: skip


_FIRST_CALL = (
    "import time; t0 = time.perf_counter(); import numpy as np; "
    "from tubeavoid.perception.clustering import cluster_points; t1 = time.perf_counter(); "
    "cluster_points(np.random.default_rng(0).uniform(0, 5, (1000, 3)), 0.4); "
    "t2 = time.perf_counter(); print(t1 - t0, t2 - t1)"
)


def compile_table() -> None:
    print("\nnumba compile cost: first cluster_points call in a fresh process (s)")
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("cold (empty cache)", "cached"):
            out = subprocess.run(
                [sys.executable, "-c", _FIRST_CALL],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            ).stdout.split()
            print(f"  {label:20s} import {float(out[0]):6.2f}   first call {float(out[1]):6.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument(
        "--families",
        nargs="+",
        default=["sim1-scan", "sim2-scan", "blobs", "uniform-40m", "uniform-10m"],
    )
    ap.add_argument("--quick", action="store_true", help="sizes up to 10k only")
    ap.add_argument(
        "--anchors",
        nargs="*",
        default=["scipy", "kdtree", "sklearn", "open3d"],
        help="anchors to run (none: cluster_points alone)",
    )
    ap.add_argument("--no-flights", action="store_true")
    ap.add_argument("--no-compile", action="store_true")
    args = ap.parse_args()
    sizes = [n for n in args.sizes if not args.quick or n <= 10_000]
    anchors, missing = _anchors()
    anchors = {a: fn for a, fn in anchors.items() if a in args.anchors}
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for a, why in missing.items():
        print(f"anchor {a} skipped: {why}")
    rng = np.random.default_rng(2026)
    family_table(args.families, sizes, anchors, rng)
    if not args.no_flights:
        flight_table(rng)
    if not args.no_compile:
        compile_table()
    print(f"\nload average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
