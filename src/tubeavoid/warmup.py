"""Compile (or load from numba's cache) the onboard kernels before they are needed.

The perception, tracking and guidance kernels are compiled by numba on their
first call and cached next to the sources (``cache=True``). On a fresh install
the first scan therefore takes seconds: the compilation of every kernel it
reaches. Afterwards each process still loads the cached machine code on first
use (a fraction of a second).

* :func:`warm_kernels` calls every kernel a law's pipeline uses, on a
  synthetic encounter, so that a vehicle's process can pay that cost at boot
  rather than on its first scan. The calls go through the public functions
  (the guidance laws, then an :class:`~tubeavoid.avoider.Avoider` on a few
  simulated scans), so they compile exactly the signatures a flight uses.
* :func:`start_warmup` runs it in a second process: guidance first, then
  the simulator's vehicle kernels, then the pipeline's scans.
* :func:`warm_front_kernels` compiles, in the calling process, the kernels a
  flight reaches first: the LiDAR cast, ground segmentation, clustering, the
  sphere fits and the vehicle.
* :func:`prepare_kernels` (``tubeavoid demo``, ``reproduce``, ``run`` and a
  local ``campaign``) calls it without the vehicle; when its first kernel
  had to be compiled (a fresh install), it starts the warm-up process
  (guidance, the vehicle, tracking) and waits for it before flying: the two
  halves compile on two cores, each kernel once (measured figures of the
  demo's first run: README, Speed). A kernel
  that both processes reach is compiled twice, with the same result (numba
  writes a cache entry atomically, and a kernel's machine code does not
  depend on which process compiled it).
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable, Sequence

import numpy as np

__all__ = ["prepare_kernels", "start_warmup", "warm_front_kernels", "warm_kernels"]

_VEHICLE_VELOCITY = np.array([3.4, 0.0, 0.0])
"""The synthetic flights' vehicle velocity: north at cruise, NED, m/s."""
_SPHERE_CENTRES = np.array([[14.0, 0.3, 0.0], [16.0, -5.0, 0.0]])
"""Centres at t = 0 of the two spheres the synthetic scans see, NED, m."""
_SPHERE_VELOCITIES = np.array([[-2.0, 0.0, 0.0], [0.0, 1.5, 0.0]])
"""Their velocities, closing on the vehicle, NED, m/s."""
_SPHERE_RADII = np.array([1.5, 1.0])
"""Their radii, m."""


def warm_kernels(
    algorithms: Sequence[str] = ("tube-safe",), scenes: bool = True, vehicle: bool = True
) -> float:
    """Run every compiled kernel of the laws' onboard pipelines once.

    Parameters
    ----------
    algorithms : sequence of str
        Registry names of the laws (``tube``, ``cone``, ``tube-safe``, ...).
    scenes : bool
        Also 0.75 s of scans, hovering 4 m over a ground, of a lorry driving
        at the vehicle (ground segmentation, the structure split and the
        structure motion kernels; 1.3-1.6 s of compilation of the motion
        kernels alone on a cold cache).
    vehicle : bool
        Also the simulator's vehicle kernels (controller and RK4 tick, the
        loop's block of ticks), by a 0.1 s obstacle-free simulation, after
        guidance and association (about 3 s of compilation on a cold cache,
        0.2 s to load).

    Returns
    -------
    float
        Wall time spent, s: the compilation on a cold cache, loading on a warm one.
    """
    from tubeavoid.avoider import Avoider
    from tubeavoid.guidance.registry import get_law
    from tubeavoid.params import AllParams, LidarParams
    from tubeavoid.types import ObstacleEstimate
    from tubeavoid.world import lidar_scan

    t0 = time.perf_counter()
    params = AllParams()
    # 1. Guidance: two spheres on a collision course with a vehicle flying
    # north at cruise (eq. 4 finds both), so that every law builds, ranks and
    # checks candidates, and the candidate verdicts of the run logs.
    r, v, goal = np.zeros(3), _VEHICLE_VELOCITY, np.array([30.0, 0.0, 0.0])
    threats = [
        ObstacleEstimate(np.array([12.0, 0.5, 0.0]), np.array([-1.0, 0.0, 0.0]), np.zeros(3), 3.0),
        ObstacleEstimate(np.array([14.0, -4.0, 0.5]), np.array([0.0, 1.2, 0.0]), np.zeros(3), 2.5),
    ]
    for name in algorithms:
        guide = get_law(name).bind(params)
        if guide is None:
            continue
        decision = guide(r, v, goal, threats)
        if decision.candidate_verdict is not None and decision.candidates is not None:
            decision.candidate_verdict(np.arange(min(8, decision.candidates.shape[0])))
    # 2. Association's reach test and shared-cluster split, which the scans
    # below do not reach (they need converged tracks touching a cluster):
    # one cluster spanning two converged tracks' spheres, with a far tail.
    from tubeavoid.tracking.association import associate

    dirs = np.random.default_rng(0).normal(size=(120, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    cluster = np.vstack([dirs[:60], dirs[60:] + [2.5, 0.0, 0.0], [[6.0, 0.0, 0.0]]])
    now = np.array([[0.0, 0.0, 0.0], [2.5, 0.0, 0.0]])
    samples = now[:, None, :] + np.linspace(-0.5, 0.0, 5)[None, :, None] * [1.0, 0.0, 0.0]
    centre = cluster.mean(axis=0)
    associate(samples, np.ones(2), now, np.ones(2, dtype=bool), [cluster], centre[None, :],
              np.array([np.linalg.norm(cluster - centre, axis=1).max()]), 0.4, 2.0)
    if vehicle:
        # The simulator's vehicle: the loop's own call, with a flight's
        # argument types. Before the pipeline's scans: in
        # :func:`prepare_kernels` the job compiles the front kernels
        # meanwhile, which the scans below then load instead of compiling
        # them a second time.
        _fly_free()
    # 3. The pipeline: two spheres closing on the vehicle for 1.5 s, seen by
    # the LiDAR, so that ground segmentation, clustering, the sphere fits,
    # association, the Kalman filters and guidance run on real-looking scans.
    lidar = LidarParams()
    centres0, vel, radii = _SPHERE_CENTRES, _SPHERE_VELOCITIES, _SPHERE_RADII
    for name in algorithms:
        av = Avoider(params, name)
        for k in range(30):
            t = 0.05 * k
            pos = v * t
            scan = lidar_scan(pos, centres0 + vel * t, radii, lidar, time_s=t)
            av.step(t, scan.points, pos, v, goal, pos)
    if scenes:
        # 4. A scene: the ground 4 m below and a lorry driving at the vehicle
        # (structure whose motion is registered from the seventh scan on).
        from tubeavoid.world import Box, GroundPlane

        ground = GroundPlane(4.0)
        lorry = Box((18.0, 0.0, 1.75), (10.0, 2.5, 4.5), 0.0, (-3.0, 0.0, 0.0))
        av = Avoider(params, algorithms[0] if algorithms else "tube-safe")
        for k in range(16):
            t = 0.05 * k
            scan = lidar_scan(np.zeros(3), np.zeros((0, 3)), np.zeros(0), lidar, time_s=t,
                              statics=[ground, lorry.at(t)])
            av.step(t, scan.points, np.zeros(3), np.zeros(3), goal, np.zeros(3))
    return time.perf_counter() - t0


_FRONT_MODULES = (
    "tubeavoid.world.lidar", "tubeavoid.perception.ground", "tubeavoid.perception.numpy_order",
    "tubeavoid.perception.clustering", "tubeavoid.perception.bounding",
    "tubeavoid.vehicle.control", "tubeavoid.vehicle.dynamics", "tubeavoid.vehicle.model",
)
"""Modules of the kernels :func:`warm_front_kernels` reaches."""


def warm_front_kernels(
    vehicle: bool = True,
    on_compile: Callable[[], None] | None = None,
    stop_if_cached: bool = False,
) -> int:
    """Compile (or load) the kernels a simulated flight reaches first, in order.

    The LiDAR's sphere cast, ground segmentation, clustering and the sphere
    fits, on three scans of two spheres 12-16 m ahead (``perceive_scene``
    with the default parameters, as :class:`~tubeavoid.avoider.Avoider` calls
    it; the last scan also with a rim fragment and a block that no sphere
    fits, for the fits' fallbacks and the structure test), then the
    vehicle's controller, RK4 tick and block of ticks (a 0.1 s obstacle-free
    simulation). With :func:`start_warmup` compiling guidance and tracking
    on the other core, a job that calls this first and then waits for the
    warm-up process (when this compiled anything) finds every kernel of its
    flights in the cache.

    Parameters
    ----------
    vehicle : bool
        Also the simulator's vehicle kernels (about 2.5 s on a cold cache).
    on_compile : callable, optional
        Called once, right after the LiDAR's cast, if that was compiled
        rather than loaded (a fresh cache: the rest takes seconds), so that
        a job can say so.
    stop_if_cached : bool
        Return right after the LiDAR's cast when it came from the cache (a job
        whose own process flies nothing, such as a campaign's parent, then
        loads nothing more).

    Returns
    -------
    int
        Number of kernel signatures this call compiled: 0 when everything
        came from numba's cache (or was compiled before in this process).
    """
    from tubeavoid.params import (
        GroundSegmentationParams,
        LidarParams,
        StructureParams,
        TrackingParams,
    )
    from tubeavoid.perception.pipeline import perceive_scene
    from tubeavoid.world import lidar_scan

    before = _compiled(_FRONT_MODULES)
    cast_before = _compiled(("tubeavoid.world.lidar",))
    lidar = LidarParams()
    centres0, vel, radii = _SPHERE_CENTRES, _SPHERE_VELOCITIES, _SPHERE_RADII
    v = _VEHICLE_VELOCITY
    # Four returns on the far rim of the first sphere, apart from its cap: a
    # fragment too small to fit (the centroid fallback) on a fitted shell
    # (the rim-fragment test).
    u = np.array([[0.0, 1.0, 0.1], [0.05, 1.0, 0.0], [0.0, 1.0, -0.1], [-0.05, 1.0, 0.05]])
    rim = centres0[0] + radii[0] * u / np.linalg.norm(u, axis=1, keepdims=True)
    # And a 2 m block of scattered returns (no sphere fits it, too large for
    # a part, not thin: the structure test turns it down).
    block = np.random.default_rng(0).uniform(-1.0, 1.0, (200, 3)) + [8.0, 8.0, 0.0]
    for k in range(3):
        t = 0.05 * k
        scan = lidar_scan(v * t, centres0 + vel * t, radii, lidar, time_s=t)
        if k == 0:
            fresh = _compiled(("tubeavoid.world.lidar",)) > cast_before
            if fresh and on_compile is not None:
                on_compile()
            if not fresh and stop_if_cached:
                return 0
        pts = np.vstack([scan.points, rim + vel[0] * t, block]) if k == 2 else scan.points
        perceive_scene(pts, TrackingParams(), v * t, GroundSegmentationParams(),
                       StructureParams())
    if vehicle:
        _fly_free()
    return _compiled(_FRONT_MODULES) - before


def _compiled(modules: Sequence[str]) -> int:
    """Kernel signatures this process compiled (not loaded) in ``modules``."""
    import importlib

    n = 0
    for name in modules:
        for obj in vars(importlib.import_module(name)).values():
            stats = getattr(obj, "stats", None)
            if stats is not None and hasattr(stats, "cache_misses"):
                n += sum(stats.cache_misses.values())
    return n


def _fly_free() -> None:
    """The loop's own vehicle call, with a flight's argument types: a 0.1 s
    obstacle-free simulation without perception."""
    from tubeavoid.scenario import scenario_from_dict
    from tubeavoid.sim import simulate

    free = {"name": "warmup", "duration_s": 0.1,
            "uav": {"position": [0.0, 0.0, 0.0], "goal": [30.0, 0.0, 0.0]}}
    simulate(scenario_from_dict(free), "none", perception=False)


def _warm(algorithms: tuple[str, ...], scenes: bool, vehicle: bool) -> None:
    try:
        warm_kernels(algorithms, scenes, vehicle)
    except Exception:  # noqa: BLE001 - best effort: the job compiles what is missing itself
        pass


def start_warmup(
    algorithms: Sequence[str] = ("tube-safe",), scenes: bool = False, vehicle: bool = True
) -> multiprocessing.Process | None:
    """Start :func:`warm_kernels` in a background process (daemon, spawned).

    Parameters
    ----------
    algorithms : sequence of str
        Registry names of the laws the job will fly.
    scenes : bool
        Also the scene kernels (ground, structure); default off: the paper's
        scenarios (``tubeavoid demo``) have no ground.
    vehicle : bool
        Also the simulator's vehicle kernels (default: the demo simulates).

    Returns
    -------
    multiprocessing.Process or None
        The started process (it ends by itself; a daemon, so it never keeps
        the job alive), or None when no process could be started.
    """
    try:
        proc = multiprocessing.get_context("spawn").Process(
            target=_warm, args=(tuple(algorithms), scenes, vehicle), daemon=True,
            name="tubeavoid-warmup",
        )
        proc.start()
    except (OSError, RuntimeError):
        return None
    return proc


def prepare_kernels(
    algorithms: Sequence[str],
    scenes: bool = False,
    notice: Callable[[], None] | None = None,
    wait_s: float = 300.0,
    only_if_fresh: bool = False,
) -> bool:
    """Have every kernel of a simulated flight compiled or loaded, on two cores.

    :func:`warm_front_kernels` in this process, without the vehicle. When its
    first kernel had to be compiled (a fresh install), the second half
    (guidance, the vehicle and tracking: :func:`warm_kernels`) compiles
    meanwhile in a process of :func:`start_warmup`, and this waits for it,
    instead of compiling it again at the first scans. From the cache nothing
    is started.

    Parameters
    ----------
    algorithms : sequence of str
        Registry names of the laws the job will fly.
    scenes : bool
        The job's scenes have ground or static structure (their kernels too).
    notice : callable, optional
        Called once when the cache turns out to be fresh (the job can say
        that the first run takes longer).
    wait_s : float
        Longest wait for the second process, s (about 10 s on this 2-core
        machine); past it the job compiles what is missing itself.
    only_if_fresh : bool
        Load nothing more when the first kernel came from the cache (for a
        job whose own process flies nothing: a campaign's parent, whose
        workers load what they use).

    Returns
    -------
    bool
        Whether anything was compiled here (a fresh cache).
    """
    started: list[multiprocessing.Process | None] = []

    def fresh() -> None:
        started.append(start_warmup(tuple(algorithms), scenes=scenes, vehicle=True))
        if notice is not None:
            notice()

    # The vehicle compiles in the second process (after guidance), which
    # balances the two cores: about 9 s of front kernels here against 6 s of
    # guidance and 3 s of vehicle there, on this 2-core machine. From the
    # cache it is loaded at the first tick.
    compiled = warm_front_kernels(vehicle=False, on_compile=fresh,
                                  stop_if_cached=only_if_fresh) > 0
    if started and started[0] is not None:
        started[0].join(timeout=wait_s)
    return compiled

