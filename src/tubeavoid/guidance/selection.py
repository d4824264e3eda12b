"""Candidate ranking, the pruning check (eqs. 12-14), fallbacks.

Shared by the bounding tube (:mod:`tubeavoid.guidance.tube`) and the cone
baseline (:mod:`tubeavoid.guidance.cone`). All vectors NED world frame, SI.

Ranking is a total order so that the same input always gives the same
output: a score (d_s of eq. 11 for the tube, an angle for the cone) is
rounded to a fixed quantum and ties go to the lowest candidate index
(generation order).

The pruning of Table 1 walks the ranked list and returns the first candidate
whose flight passes the check. It is done lazily and exactly:

* the keys are sorted (numpy's vectorised sort of the int64 key values,
  which end in the candidate index);
* the ranked candidates are then visited one by one by a compiled loop
  (numba, cached), which stops at the first that passes. Each is first
  screened: the squared distance to an obstacle along the flight is a
  quartic in time, and it is evaluated at the three check samples nearest
  its closest approach (the linearised one, refined by a Newton step). Those
  samples belong to the check's own sample set, so a screened-out candidate
  is a true rejection. The candidate's own obstacle is screened first, the
  others only if it survives; a survivor is then checked on every sample.

Typically thousands of candidates (the goal side of a tube) are rejected
before the first pass; the screen makes each rejection cost a few dozen
arithmetic operations instead of a hundred samples per obstacle, and the
loop does no work on the candidates after the chosen one.

Internally candidate arrays are component-major, shape (3, N): numpy is
several times faster on contiguous rows than on (N, 3) with a tiny last axis.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = [
    "unit_rows",
    "basis_components",
    "orthonormal_basis",
    "ranking_keys",
    "iter_ranked_chunks",
    "FlightChecker",
    "path_clearances",
    "SelectionResult",
    "first_passing",
    "CheckVerdict",
    "MaskVerdict",
    "escape_point",
    "CLEARANCE_TIE_M",
]

CLEARANCE_TIE_M = 1e-9
"""Clearances within this of the best count as ties in the fallback, m (ties go
to the lowest rank)."""

_MAX_KEY = 2**62
"""Composite keys stay below this (int64 headroom)."""

_NEWTON_STEPS = 1
"""Newton steps from the linearised closest approach in the screen."""

_BLOCK = 256
"""Candidates whose own-obstacle screens are computed together (vectorised)."""

_TURN_PROBE_STRIDE = 4
"""The selection's walk visits every 4th sample of a candidate's turning flight
(0.2 s at the 0.05 s step), against the candidate's own obstacle, before the
rest, and checks the turn before the exact straight check: a flight that
enters an r_s is then usually rejected after a fraction of the work.
Verdicts, and the clearance of the chosen candidate, do not depend on it."""


def unit_rows(x: np.ndarray, eps: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """Row-normalise ``x`` (..., 3); rows with norm <= eps are left as zeros.

    Returns
    -------
    unit : ndarray, shape (..., 3)
    norm : ndarray, shape (...)
    """
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    norm = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    ok = norm > eps
    unit = np.where(ok[..., None], x / np.where(ok, norm, 1.0)[..., None], 0.0)
    return unit, norm


def basis_components(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal basis of the planes normal to unit vectors, component-major.

    Branch-free construction of Duff et al., "Building an orthonormal basis,
    revisited" (JCGT 2017): with ``s = sign(n_z)``, ``a = -1 / (s + n_z)``,
    ``b = n_x n_y a``: ``d1 = (1 + s n_x^2 a, s b, -s n_x)`` and
    ``d2 = (b, s + n_y^2 a, -n_y)``; (d1, d2, n) is right-handed and
    ``|s + n_z| >= 1``, so it never divides by a small number.

    Parameters
    ----------
    n : ndarray, shape (3, K)
        Unit normals (rows x, y, z).

    Returns
    -------
    d1, d2 : ndarray, shape (3, K)
    """
    x, y, z = n[0], n[1], n[2]
    s = np.copysign(1.0, z)
    a = -1.0 / (s + z)
    b = x * y * a
    d1 = np.empty_like(n)
    d2 = np.empty_like(n)
    d1[0] = 1.0 + s * x * x * a
    d1[1] = s * b
    d1[2] = -s * x
    d2[0] = b
    d2[1] = s + y * y * a
    d2[2] = -y
    return d1, d2


def orthonormal_basis(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal basis (d1, d2) of the plane normal to each unit vector.

    Any basis of the null space of ``n^T`` gives the same circle in
    eq. (10); a fixed, deterministic one (:func:`basis_components`) makes
    the phi = 0 point, hence the tie-break, reproducible.

    Parameters
    ----------
    normals : ndarray, shape (K, 3)
        Unit normals (any frame; NED here).

    Returns
    -------
    d1, d2 : ndarray, shape (K, 3)
        Unit vectors, orthogonal to each other and to ``normals``, with
        (d1, d2, n) right-handed.
    """
    d1, d2 = basis_components(np.ascontiguousarray(np.asarray(normals, dtype=float).T))
    return d1.T, d2.T


def ranking_keys(score: np.ndarray, quantum: float) -> np.ndarray:
    """Unique int64 keys ordering by ``score`` rounded to ``quantum``, then index.

    Parameters
    ----------
    score : ndarray, shape (N,)
        Non-negative scores, smaller is better.
    quantum : float
        Scores equal within this resolution are ties (same unit as ``score``).

    Returns
    -------
    ndarray, shape (N,), int64
        ``round(score / quantum) * N + index``.
    """
    n = score.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    top = float(score.max())
    # Coarsen the quantum only for absurdly large scores, so keys never overflow.
    q = max(quantum, top * (n + 1) / _MAX_KEY)
    if math.isfinite(top) and score.dtype == np.float64:
        keys = np.empty(n, dtype=np.int64)
        if _keys_into(score, q, keys):
            return keys
    return np.rint(score / q).astype(np.int64) * n + np.arange(n, dtype=np.int64)


@njit(cache=True)
def _keys_into(score: np.ndarray, q: float, out: np.ndarray) -> bool:
    """``out = rint(score / q) * N + index`` in one pass (False, ``out`` partly
    written, if some score is not finite or negative)."""
    n = score.size
    for i in range(n):
        x = np.rint(score[i] / q)
        if not (x >= 0.0 and x < 9.2e18):
            return False
        out[i] = np.int64(x) * n + i
    return True


def iter_ranked_chunks(keys: np.ndarray, first: int = 4096) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(rank_of_first, indices)`` chunks in ascending key order.

    Keys from :func:`ranking_keys` are unique and end in the candidate index
    (``key % N``), so sorting the key values, which numpy does several times
    faster than an ``argsort``, gives the order. The first chunk is the
    ``first`` smallest keys (a partition, then a sort of those); the rest is
    sorted only if the consumer asks for it.

    Parameters
    ----------
    keys : ndarray, shape (N,), int64
        Keys from :func:`ranking_keys`.
    first : int
        Size of the first chunk.

    Yields
    ------
    start : int
        Rank of the chunk's first element in the full sorted order.
    indices : ndarray of int
        Indices into ``keys``, sorted by key.
    """
    n = keys.shape[0]
    if n == 0:
        return
    if n > first:
        yield 0, np.sort(np.partition(keys, first - 1)[:first]) % n
        yield first, np.sort(keys)[first:] % n
    else:
        yield 0, np.sort(keys) % n


@njit(cache=True, inline="always")
def _horner(c0: float, c1: float, c2: float, c3: float, c4: float, t: float) -> float:
    """``c0 + c1 t + c2 t^2 + c3 t^3 + c4 t^4``."""
    return (((c4 * t + c3) * t + c2) * t + c1) * t + c0


@njit(cache=True, inline="always")
def _flight(x: float, y: float, z: float, r: np.ndarray, v_avg: float):
    """Flight to one candidate: v_p (3 floats), |v_p|^2 and t_go (eqs. 12-14)."""
    d0, d1, d2 = x - r[0], y - r[1], z - r[2]
    lp = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)  # eq. (12)
    t_go = lp / v_avg  # eq. (13)
    if lp > 0.0:
        scale = v_avg / lp
        return d0 * scale, d1 * scale, d2 * scale, v_avg * v_avg, t_go  # eq. (14)
    return 0.0, 0.0, 0.0, 0.0, t_go


@njit(cache=True, inline="always")
def _coefficients(o: np.ndarray, w0: float, w1: float, w2: float, vv: float):
    """Quartic coefficients c1, c2, c3 of the squared distance to the obstacle of
    row ``o`` of the checker's table."""
    dvp = o[0] * w0 + o[1] * w1 + o[2] * w2
    vvp = o[3] * w0 + o[4] * w1 + o[5] * w2
    avp = o[6] * w0 + o[7] * w1 + o[8] * w2
    c1 = 2.0 * (dvp - o[9])
    c2 = vv - 2.0 * vvp + o[10]
    c3 = o[11] - avp
    return c1, c2, c3


@njit(cache=True, inline="always")
def _screen_one(o: np.ndarray, w0: float, w1: float, w2: float, vv: float, t_go: float,
                step: float) -> float:  # fmt: skip
    """Upper bound on the clearance from the obstacle of row ``o``: the quartic
    at the three grid samples nearest its closest approach (linearised, then
    Newton steps). Branch-free, so that a loop of it vectorises."""
    c1, c2, c3 = _coefficients(o, w0, w1, w2, vv)
    c0, c4, da = o[12], o[13], o[14]
    # Closest approach of the linearised motion D + t W (W = 0 gives c1 = 0, t = 0).
    t = (c1 * -0.5) / (c2 + da + 1e-300)
    t = min(max(t, 0.0), t_go)
    # Newton on f'(t) / 2 toward the quartic's closest approach, only where f is convex.
    for _ in range(_NEWTON_STEPS):
        g = ((2.0 * c4 * t + 1.5 * c3) * t + c2) * t + 0.5 * c1
        dg = (6.0 * c4 * t + 3.0 * c3) * t + c2
        t = t - (g / dg if dg > 1e-12 else 0.0)
        t = min(max(t, 0.0), t_go)
    k = np.rint(t * (1.0 / step))
    f = np.inf
    for off in (-1.0, 0.0, 1.0):
        tk = min(max(k + off, 0.0) * step, t_go)
        f = min(f, _horner(c0, c1, c2, c3, c4, tk))
    return math.sqrt(max(f, 0.0)) - o[15]


@njit(cache=True)
def _exact_one(o: np.ndarray, w0: float, w1: float, w2: float, vv: float, t_go: float,
               step: float, stop: bool) -> float:  # fmt: skip
    """Clearance from the obstacle of row ``o`` over every check sample
    ``min(k step, t_go)``; with ``stop``, the clearance at the first sample
    found within r_s (an upper bound on the exact value, <= 0) as soon as
    there is one."""
    c1, c2, c3 = _coefficients(o, w0, w1, w2, vv)
    c0, c4, radius = o[12], o[13], o[15]
    r2 = radius * radius
    n_s = int(math.floor(t_go / step)) + 2
    f = np.inf
    for k in range(n_s):
        fk = _horner(c0, c1, c2, c3, c4, min(k * step, t_go))
        f = min(f, fk)
        if stop and fk <= r2 and math.sqrt(max(fk, 0.0)) - radius <= 0.0:
            break
    return math.sqrt(max(f, 0.0)) - radius


@njit(cache=True)
def _screen(i: int, X, Y, Z, r, obs, v_avg, step, own: int, first: int, stop: bool):
    """Screen bound of candidate ``i``: ``(bound, obstacle, complete)``.

    The candidate's own obstacle ``own`` (-1: none) is screened first and its
    bound returned if it is <= 0 (a rejection); otherwise every obstacle is
    screened, ``first`` first, and the bound is their least one. With ``stop``
    the screen ends at the first obstacle with a bound <= 0 (still an upper
    bound on the clearance, ``complete`` False). ``obstacle`` is the one that
    gave the returned bound."""
    w0, w1, w2, vv, t_go = _flight(X[i], Y[i], Z[i], r, v_avg)
    best, arg = np.inf, -1
    if own >= 0:
        best, arg = _screen_one(obs[own], w0, w1, w2, vv, t_go, step), own
        if best <= 0.0:
            return best, arg, True
    n = obs.shape[0]
    for m in range(-1, n):
        j = first if m < 0 else m
        if j < 0 or j == own or (m >= 0 and j == first):
            continue
        b = _screen_one(obs[j], w0, w1, w2, vv, t_go, step)
        if b < best:
            best, arg = b, j
        if stop and best <= 0.0:
            return best, arg, False
    return best, arg, True


@njit(cache=True)
def _exact(i: int, X, Y, Z, r, obs, v_avg, step, first: int, stop: bool):
    """Exact clearance of candidate ``i`` over every obstacle and sample:
    ``(clearance, complete)``. With ``stop`` it ends at the first sample within
    an r_s (obstacle ``first`` checked first), returning an upper bound <= 0
    with ``complete`` False."""
    w0, w1, w2, vv, t_go = _flight(X[i], Y[i], Z[i], r, v_avg)
    best = np.inf
    n = obs.shape[0]
    for m in range(-1, n):
        j = first if m < 0 else m
        if j < 0 or (m >= 0 and j == first):
            continue
        best = min(best, _exact_one(obs[j], w0, w1, w2, vv, t_go, step, stop))
        if stop and best <= 0.0:
            return best, False
    return best, True


@njit(cache=True)
def _evaluate(idx, X, Y, Z, r, obs, v_avg, step, source, exact: bool) -> np.ndarray:
    out = np.empty(idx.size)
    for m in range(idx.size):
        i = idx[m]
        if exact:
            out[m] = _exact(i, X, Y, Z, r, obs, v_avg, step, np.int64(-1), np.bool_(False))[0]
        else:
            own = source[i] if source.size else np.int64(-1)
            out[m] = _screen(i, X, Y, Z, r, obs, v_avg, step, own, np.int64(-1),
                             np.bool_(False))[0]  # fmt: skip
    return out


_PARTIAL, _SCREENED, _EXACT = 0, 1, 2
"""States of a visited candidate's bound: a screen stopped at its first
rejection, the full screen (possibly tightened by a stopped exact check), exact."""


@njit(cache=True)
def _visit(i, X, Y, Z, r, obs, v_avg, step, source, bound, state, last, turn, tobs, stride):
    """Check candidate ``i``: (passes, obstacle to screen first next time).

    The screen, then the exact straight check if it survives, then (with a
    turn model, ``tobs`` not empty) its turning flight (:func:`_turn_one`).
    With ``stride`` > 1 the turn comes before the exact straight check and is
    probed coarsely: most screen survivors pass the straight check in full
    (every sample) but the turn rejects them at an early sample. The verdict
    is the same in either order; only a rejection's bound may differ (an
    upper bound <= 0 either way). Its upper bound on the clearance goes to
    ``bound[i]``, the bound's kind to ``state[i]``."""
    own = source[i] if source.size else np.int64(-1)
    ub, arg, complete = _screen(i, X, Y, Z, r, obs, v_avg, step, own, last, np.bool_(True))
    bound[i] = ub
    state[i] = _SCREENED if complete else _PARTIAL
    if ub <= 0.0:
        return False, (arg if arg != own else last)
    turn_first = stride > 1 and tobs.shape[0] > 0
    if turn_first:
        c = _turn_one(X[i], Y[i], Z[i], turn, tobs, v_avg, np.bool_(True), stride, own)
        bound[i] = min(ub, c)
        if c <= 0.0:
            return False, last
    cx, complete = _exact(i, X, Y, Z, r, obs, v_avg, step, last, np.bool_(True))
    bound[i] = min(bound[i], cx)
    if not complete:
        return False, last
    state[i] = _EXACT
    if not cx > 0.0:
        return False, last
    if tobs.shape[0] > 0 and not turn_first:
        c = _turn_one(X[i], Y[i], Z[i], turn, tobs, v_avg, np.bool_(True), stride, own)
        bound[i] = min(bound[i], c)  # a rejection's bound is an upper bound
        return c > 0.0, last
    return True, last


@njit(cache=True)
def _own_bounds(idx, X, Y, Z, r, obs, v_avg, step, source, out) -> None:
    """:func:`_screen_one` of each candidate ``idx[m]`` against its own obstacle
    (``source``; obstacle 0 if there is no source), into ``out[m]``: one loop
    over a block, which the compiler vectorises."""
    for m in range(idx.size):
        i = idx[m]
        w0, w1, w2, vv, t_go = _flight(X[i], Y[i], Z[i], r, v_avg)
        out[m] = _screen_one(obs[source[i] if source.size else 0], w0, w1, w2, vv, t_go, step)


@njit(cache=True)
def _turn_one(px, py, pz, turn, tobs, v_avg, stop=False, stride=1, own=-1):
    """Least clearance (m) of the turning flight to candidate ``(px, py, pz)``.

    ``turn`` = (r_now x, y, z, v_now x, y, z, accel, delay, step); ``tobs``
    rows (P, V, A, r_s) of the obstacles now (eq. 2 from now). The vehicle
    keeps ``v_now`` for ``delay``, then changes velocity at ``accel`` towards
    ``w = v_avg * unit(p - r_now)`` and holds it; sampled every ``step`` up to
    the straight time plus ``delay`` plus half the turn (see
    :class:`tubeavoid.guidance.tube_safe.TurnChecker`). With ``stop`` it
    returns at the first sample <= 0 (then an upper bound, <= 0); with
    ``stride`` > 1 as well, every ``stride``-th sample is visited first,
    against obstacle ``own`` alone if it is >= 0 (the candidate's own
    obstacle, which rejects most), so a flight that dips into an r_s for
    longer than ``stride`` samples is rejected after a fraction of the work.
    Without a rejection the value is the minimum over all samples and
    obstacles, whatever the order."""
    rx, ry, rz, vx, vy, vz = turn[0], turn[1], turn[2], turn[3], turn[4], turn[5]
    accel, delay, step = turn[6], turn[7], turn[8]
    dx, dy, dz = px - rx, py - ry, pz - rz
    lp = math.sqrt(dx * dx + dy * dy + dz * dz)
    k = v_avg / max(lp, 1e-9)
    ex, ey, ez = dx * k - vx, dy * k - vy, dz * k - vz  # w - v
    T = math.sqrt(ex * ex + ey * ey + ez * ez) / accel
    horizon = lp / v_avg + delay + 0.5 * T
    n_k = int(math.ceil(horizon / step))
    n_obs = tobs.shape[0]
    best = np.inf
    coarse = stride if stop and stride > 1 else 0
    if coarse:
        j0, j1 = (own, own + 1) if own >= 0 else (0, n_obs)
        for q in range(coarse, n_k + 1, coarse):
            t = q * step
            if t > horizon:
                break
            c = _turn_sample(t, rx, ry, rz, vx, vy, vz, ex, ey, ez, T, delay, tobs, j0, j1)
            if c < best:
                best = c
            if best <= 0.0:
                return best
    # Samples the coarse pass saw against every obstacle are not visited again.
    skip = coarse if coarse and own < 0 else 0
    for q in range(1, n_k + 1):
        if skip and q % skip == 0:
            continue
        t = q * step
        if t > horizon:
            break
        c = _turn_sample(t, rx, ry, rz, vx, vy, vz, ex, ey, ez, T, delay, tobs, 0, n_obs)
        if c < best:
            best = c
        if stop and best <= 0.0:
            return best
    return best


@njit(cache=True)
def _turn_sample(t, rx, ry, rz, vx, vy, vz, ex, ey, ez, T, delay, tobs, j0, j1):
    """Least clearance (m) over obstacles ``j0 .. j1 - 1`` at time ``t`` (s) of the turn."""
    tt = max(t - delay, 0.0)
    ramp = tt * tt / (2.0 * max(T, 1e-12)) if tt <= T else tt - 0.5 * T
    x = rx + vx * t + ramp * ex
    y = ry + vy * t + ramp * ey
    z = rz + vz * t + ramp * ez
    h = 0.5 * t * t
    best = np.inf
    for j in range(j0, j1):
        cx = tobs[j, 0] + tobs[j, 3] * t + tobs[j, 6] * h
        cy = tobs[j, 1] + tobs[j, 4] * t + tobs[j, 7] * h
        cz = tobs[j, 2] + tobs[j, 5] * t + tobs[j, 8] * h
        gx, gy, gz = x - cx, y - cy, z - cz
        c = math.sqrt(gx * gx + gy * gy + gz * gz) - tobs[j, 9]
        if c < best:
            best = c
    return best


@njit(cache=True)
def _turn_many(idx, X, Y, Z, turn, tobs, v_avg) -> np.ndarray:
    out = np.empty(idx.size)
    for m in range(idx.size):
        i = idx[m]
        out[m] = _turn_one(X[i], Y[i], Z[i], turn, tobs, v_avg, np.bool_(False), np.int64(1),
                           np.int64(-1))  # fmt: skip
    return out


@njit(cache=True)
def _ranked_first_pass(
    sorted_keys, X, Y, Z, r, obs, v_avg, step, source, bound, state, turn, tobs, stride
):
    """The first candidate in ascending key order whose flight passes: (rank,
    candidate), or (-1, -1). Keys end in the candidate index (``key % N``), so
    the sorted key values give the order. Every candidate visited gets an
    upper bound on its clearance in ``bound`` and its kind in ``state``. With a
    turn model (``tobs`` not empty, :func:`_turn_one`), a candidate must also pass
    its turning flight; its clearance is then the smaller of the two (for one
    the turn rejects, an upper bound <= 0: the largest-clearance fallback
    ranks those by it).

    Candidates are taken in blocks: their own-obstacle screens first, in one
    vectorised loop, then one by one in rank order (:func:`_visit` for those
    the own screen does not reject; consecutive candidates are usually
    rejected by the same obstacle, so it is screened first)."""
    n = sorted_keys.size
    own_first = source.size > 0 or obs.shape[0] == 1
    idx = np.empty(_BLOCK, dtype=np.int64)
    own = np.empty(_BLOCK)
    last = np.int64(-1)  # not a literal: one compiled _visit
    for s0 in range(0, n, _BLOCK):
        b = min(n, s0 + _BLOCK) - s0
        for m in range(b):
            idx[m] = sorted_keys[s0 + m] % n
        if own_first:
            _own_bounds(idx[:b], X, Y, Z, r, obs, v_avg, step, source, own)
        for m in range(b):
            i = idx[m]
            if own_first and own[m] <= 0.0:
                bound[i] = own[m]
                state[i] = _SCREENED
                continue
            ok, last = _visit(i, X, Y, Z, r, obs, v_avg, step, source, bound, state, last,
                              turn, tobs, stride)  # fmt: skip
            if ok:
                return s0 + m, i
    return -1, -1


@njit(cache=True)
def _complete_bounds(X, Y, Z, r, obs, v_avg, step, source, bound, state) -> None:
    """Full screens of the candidates whose screen stopped early."""
    for i in range(bound.size):
        if state[i] == _PARTIAL:
            own = source[i] if source.size else np.int64(-1)
            bound[i] = _screen(i, X, Y, Z, r, obs, v_avg, step, own, np.int64(-1),
                               np.bool_(False))[0]  # fmt: skip
            state[i] = _SCREENED


@njit(cache=True)
def _best_clearance(order, keys, X, Y, Z, r, obs, v_avg, step, bound, state, tie: float):
    """Largest exact clearance (lowest key among those within ``tie`` of it),
    visiting ``order`` (decreasing bound) until no bound can reach it."""
    top = -np.inf
    n_seen = 0
    for m in range(order.size):
        i = order[m]
        if bound[i] < top - tie:
            break
        if state[i] != _EXACT:
            bound[i] = _exact(i, X, Y, Z, r, obs, v_avg, step, np.int64(-1), np.bool_(False))[0]
            state[i] = _EXACT
        top = max(top, bound[i])
        n_seen = m + 1
    best = -1
    for m in range(n_seen):
        i = order[m]
        if bound[i] >= top - tie and (best < 0 or keys[i] < keys[best]):
            best = i
    return best


class FlightChecker:
    """The pruning check of eqs. (12)-(14) for straight flights to candidates.

    For candidate ``p`` the UAV flies from ``r`` with
    ``v_p = v_avg * unit(p - r)`` (eq. 14) for ``t_go = |p - r| / v_avg``
    (eqs. 12-13); each obstacle follows eq. (2). The squared distance is the
    quartic ``|D + t W - t^2 A / 2|^2`` with ``D = r - P``, ``W = v_p - V``.
    The samples are ``0, step, 2 step, ...`` up to ``t_go`` plus ``t_go``
    itself; a flight passes iff every sample is farther than r_s from every
    obstacle (the paper rejects on ``distance <= r_s``).

    The check and its screen are compiled (numba, cached) and run candidate
    by candidate, so that a lazy search stops at the first passing one.

    Parameters
    ----------
    r : ndarray, shape (3,)
        UAV position, NED, m.
    cand : ndarray, shape (3, N)
        Candidate aiming points, component-major, NED, m.
    P, V, A : ndarray, shape (n, 3)
        Obstacle positions (m), velocities (m/s), accelerations (m/s^2), NED.
    R : ndarray, shape (n,)
        Radii r_s, m.
    v_avg : float
        Average UAV speed of eq. (13), m/s.
    step : float
        Sampling step t_d, s.
    source : ndarray, shape (N,), int, optional
        Obstacle that produced each candidate (screened first).
    """

    def __init__(
        self,
        r: np.ndarray,
        cand: np.ndarray,
        P: np.ndarray,
        V: np.ndarray,
        A: np.ndarray,
        R: np.ndarray,
        v_avg: float,
        step: float,
        source: np.ndarray | None = None,
    ) -> None:
        self.X, self.Y, self.Z = (np.ascontiguousarray(c, dtype=np.float64) for c in cand)
        self.P, self.V, self.A, self.R = P, V, A, R
        self.r = np.ascontiguousarray(r, dtype=np.float64)
        self.v_avg, self.step = float(v_avg), float(step)
        self.source = source
        D = self.r - P  # (n, 3)
        # Per obstacle: D, V, A, D.V, |V|^2 - D.A, V.A, |D|^2 (c0), |A|^2 / 4 (c4), D.A, r_s.
        obs = np.empty((P.shape[0], 16))
        obs[:, 0:3], obs[:, 3:6], obs[:, 6:9] = D, V, A
        da = (D * A).sum(axis=1)
        obs[:, 9] = (D * V).sum(axis=1)
        obs[:, 10] = (V * V).sum(axis=1) - da
        obs[:, 11] = (V * A).sum(axis=1)
        obs[:, 12] = (D * D).sum(axis=1)
        obs[:, 13] = 0.25 * (A * A).sum(axis=1)
        obs[:, 14] = da
        obs[:, 15] = R
        self.obs = obs
        self._source = (
            np.zeros(0, dtype=np.int64)
            if source is None or P.shape[0] == 1
            else np.ascontiguousarray(source, dtype=np.int64)
        )
        # No turn model: the paper's straight check alone (a TurnChecker sets one).
        self._turn = (np.zeros(9), np.zeros((0, 10)))

    def _args(self):
        return self.X, self.Y, self.Z, self.r, self.obs, self.v_avg, self.step

    def screen(self, idx: np.ndarray) -> np.ndarray:
        """Upper bound on each candidate's clearance from a few check samples, m.

        For each obstacle the samples are the three grid points nearest the
        closest approach (the linearised one refined by Newton steps on the
        quartic's derivative, clipped to [0, t_go]). They are members of the
        full sample set, so a bound <= 0 is a true rejection. The candidate's
        own obstacle (``source``) is screened first and the others only if it
        passes: most rejections come from the candidate's own tube.
        """
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        return _evaluate(idx, *self._args(), self._source, False)

    def clearance(self, idx: np.ndarray) -> np.ndarray:
        """Exact minimum clearance over all check samples and obstacles, m.

        Returns
        -------
        ndarray, shape (len(idx),)
            ``min (distance - r_s)``; the flight passes iff it is > 0.
        """
        idx = np.ascontiguousarray(idx, dtype=np.int64)
        if idx.size == 0 or self.obs.shape[0] == 0:
            return np.full(idx.size, np.inf)
        return _evaluate(idx, *self._args(), self._source, True)


def path_clearances(
    r: np.ndarray,
    targets: np.ndarray,
    P: np.ndarray,
    V: np.ndarray,
    A: np.ndarray,
    R: np.ndarray,
    v_avg: float,
    step: float,
) -> np.ndarray:
    """Minimum predicted clearance of straight flights to each target (eqs. 12-14).

    Parameters
    ----------
    r : ndarray, shape (3,)
        UAV position, NED, m.
    targets : ndarray, shape (m, 3)
        Candidate aiming points, NED, m.
    P, V, A : ndarray, shape (n, 3)
        Obstacle positions (m), velocities (m/s), accelerations (m/s^2), NED.
    R : ndarray, shape (n,)
        Radii r_s, m.
    v_avg : float
        Average UAV speed of eq. (13), m/s.
    step : float
        Sampling step t_d, s.

    Returns
    -------
    ndarray, shape (m,)
        ``min over samples and obstacles of (distance - r_s)``, m (see
        :class:`FlightChecker`); the target passes iff it is > 0. +inf when
        there are no obstacles.
    """
    targets = np.asarray(targets, dtype=float).reshape(-1, 3)
    checker = FlightChecker(r, np.ascontiguousarray(targets.T), P, V, A, R, v_avg, step)
    return checker.clearance(np.arange(targets.shape[0]))


@dataclass(frozen=True)
class SelectionResult:
    """Outcome of :func:`first_passing`.

    Attributes
    ----------
    index : int or None
        Candidate index of the first passing candidate in ranked order, or
        of the largest-clearance candidate when none passed.
    passed : bool
        Some candidate passed the check.
    n_rejected : int
        Candidates rejected before ``index`` (all of them if none passed).
    clearance : float
        Clearance of ``index``, m.
    """

    index: int | None
    passed: bool
    n_rejected: int
    clearance: float


def first_passing(
    keys: np.ndarray,
    checker: FlightChecker,
    find_best: bool = True,
) -> SelectionResult:
    """First candidate in key order whose flight passes the check, found lazily.

    Parameters
    ----------
    keys : ndarray, shape (N,), int64
        Unique ranking keys.
    checker : FlightChecker
        The check of eqs. (12)-(14) over the same N candidates.
    find_best : bool
        When every candidate fails, search the largest-clearance one (the
        tube's fallback); False returns ``index`` None at once.

    Returns
    -------
    SelectionResult
        When every candidate fails, ``index`` is the candidate with the
        largest exact clearance (lowest rank among equals), found by
        branch and bound on the screening bounds.
    """
    n = keys.shape[0]
    if n == 0:
        return SelectionResult(None, False, 0, -np.inf)
    if checker.obs.shape[0] == 0:
        first = int(np.argmin(keys))
        return SelectionResult(first, True, 0, np.inf)
    bound = np.full(n, np.inf)  # upper bounds on clearance, of the kind in `state`
    state = np.full(n, _PARTIAL, dtype=np.int8)
    args = checker._args()
    turn, tobs = checker._turn
    # The turn of a candidate is probed coarsely first (a faster rejection)
    # unless the largest-clearance fallback may rank rejections by their bounds.
    stride = 1 if find_best else _TURN_PROBE_STRIDE
    rank, i = _ranked_first_pass(
        np.sort(keys), *args, checker._source, bound, state, turn, tobs, stride)
    if rank >= 0:
        return SelectionResult(int(i), True, int(rank), float(bound[i]))
    if not find_best:
        return SelectionResult(None, False, n, -np.inf)
    # Nothing passed: exact maximum of the clearance, visiting by decreasing bound
    # (bounds are >= exact values, so nothing within the tie tolerance is missed).
    _complete_bounds(*args, checker._source, bound, state)
    # Only candidates whose bound reaches the exact clearance of the best-bounded
    # one (less the tie tolerance) can be the answer: sort those alone.
    first = np.array([int(np.argmax(bound))])
    _best_clearance(first, keys, *args, bound, state, CLEARANCE_TIE_M)
    near = np.flatnonzero(bound >= bound[first[0]] - CLEARANCE_TIE_M)
    order = near[np.argsort(-bound[near], kind="stable")]
    best = int(_best_clearance(order, keys, *args, bound, state, CLEARANCE_TIE_M))
    return SelectionResult(best, False, n, float(bound[best]))


class CheckVerdict:
    """Pruning verdicts of a :class:`FlightChecker`, evaluated on demand.

    ``verdict(rows)`` is ``checker.clearance(rows) > 0``: the very test by
    which :func:`first_passing` accepts a candidate, for any candidates, also
    those the lazy walk never reached. As there, the screen goes first (a
    bound <= 0 is a true rejection) and only its survivors get the exact
    check. For :attr:`GuidanceDecision.candidate_verdict
    <tubeavoid.types.GuidanceDecision>` (logs and replays); the decision does
    not depend on it.
    """

    __slots__ = ("_checker",)

    def __init__(self, checker: FlightChecker) -> None:
        self._checker = checker

    def __call__(self, rows: np.ndarray) -> np.ndarray:
        """Bool array: True where candidate ``rows[i]`` passes the check."""
        idx = np.asarray(rows, dtype=np.intp).reshape(-1)
        passed = self._checker.screen(idx) > 0.0
        alive = np.flatnonzero(passed)
        if alive.size:
            passed[alive] = self._checker.clearance(idx[alive]) > 0.0
        return passed


class MaskVerdict:
    """Pruning verdicts already computed for every candidate (``kept`` mask)."""

    __slots__ = ("_kept",)

    def __init__(self, kept: np.ndarray) -> None:
        self._kept = np.asarray(kept, dtype=bool)

    def __call__(self, rows: np.ndarray) -> np.ndarray:
        """Bool array: ``kept[rows]``."""
        return self._kept[np.asarray(rows, dtype=np.intp).reshape(-1)]


def escape_point(
    r: np.ndarray,
    P: np.ndarray,
    V: np.ndarray,
    R: np.ndarray,
    margin: float,
) -> np.ndarray:
    """Aiming point that leads radially out of every sphere containing the UAV.

    The direction is the penetration-weighted sum of the outward normals
    ``unit(r - P_j)`` of the spheres with ``|r - P_j| <= R_j``; the point lies
    on that ray ``margin`` metres beyond the farthest exit from those spheres.
    A UAV exactly at a centre leaves perpendicular to that obstacle's
    velocity (out of its path), or upwards (-z) if the obstacle is static.

    Parameters
    ----------
    r : ndarray, shape (3,)
        UAV position, NED, m.
    P, V : ndarray, shape (n, 3)
        Obstacle positions (m) and velocities (m/s), NED.
    R : ndarray, shape (n,)
        Radii r_s, m.
    margin : float
        Distance beyond the sphere surface, m.

    Returns
    -------
    ndarray, shape (3,)
        Escape aiming point, NED, m.
    """
    rel = r - P
    dist = np.sqrt((rel * rel).sum(axis=1))
    inside = np.flatnonzero(dist <= R)
    normals = np.empty((inside.size, 3))
    for row, j in enumerate(inside):
        if dist[j] > 1e-9:
            normals[row] = rel[j] / dist[j]
        else:
            speed = float(np.linalg.norm(V[j]))
            if speed > 1e-9:
                d1, _ = orthonormal_basis((V[j] / speed)[None, :])
                normals[row] = d1[0]
            else:
                normals[row] = (0.0, 0.0, -1.0)
    depth = R[inside] - dist[inside]
    direction = (depth[:, None] * normals).sum(axis=0)
    norm = float(np.linalg.norm(direction))
    if norm <= 1e-9 * max(1.0, float(depth.sum())):
        # Opposite normals cancel (UAV midway between two spheres): take the deepest.
        direction = normals[int(np.argmax(depth))]
    else:
        direction = direction / norm
    # Exit distance along the ray from each containing sphere: s = -b + sqrt(b^2 - c).
    b = rel[inside] @ direction
    c = dist[inside] ** 2 - R[inside] ** 2
    s_exit = -b + np.sqrt(np.maximum(b * b - c, 0.0))
    return r + (float(s_exit.max()) + margin) * direction
