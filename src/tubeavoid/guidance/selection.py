"""Candidate ranking, the pruning check (eqs. 12-14), fallbacks.

Shared by the bounding tube (:mod:`tubeavoid.guidance.tube`) and the cone
baseline (:mod:`tubeavoid.guidance.cone`). All vectors NED world frame, SI.

Ranking is a total order so that the same input always gives the same
output: a score (d_s of eq. 11 for the tube, an angle for the cone) is
rounded to a fixed quantum and ties go to the lowest candidate index
(generation order).

The pruning of Table 1 walks the ranked list and returns the first candidate
whose flight passes the check. It is done lazily and exactly:

* the keys are ordered a chunk at a time: the smallest eighth of them (at
  least 2048; an
  in-place partition, then numpy's sort of the int64 key values, which end
  in the candidate index), walked, and only if no candidate there passes,
  the next chunk (twice as large), and so on;
* each chunk is walked by a compiled loop (numba, cached) in blocks of 256
  consecutive ranks. A block is first screened: the squared distance to an
  obstacle along the flight is a quartic in time, and it is evaluated at the
  three check samples nearest its closest approach (the linearised one,
  refined by a Newton step). Those samples belong to the check's own sample
  set, so a screened-out candidate is a true rejection. The screen is a
  cascade, one obstacle at a time over the block's survivors (the obstacle
  that has rejected most so far first), each pass a vectorised loop over
  contiguous arrays;
* the survivors are then checked one by one in rank order, on every sample
  (with a turn model, the turning flight first, probed obstacle by obstacle),
  and the walk stops at the first that passes.

Typically thousands of candidates (the goal side of a tube) are rejected
before the first pass; the screen makes each rejection cost a few dozen
arithmetic operations instead of a hundred samples per obstacle, and the walk
does no work beyond the block of the chosen candidate. Which candidates are
screened out, in which order, changes only the work: the verdicts, hence the
chosen candidate and its rank, are those of checking every candidate in rank
order on every sample.

Internally candidate arrays are component-major, shape (3, N): numpy is
several times faster on contiguous rows than on (N, 3) with a tiny last axis.
"""

from __future__ import annotations

import math
import threading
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

MAX_KEY = 2**62
"""Composite keys stay below this (int64 headroom)."""

_NEWTON_STEPS = 1
"""Newton steps from the linearised closest approach in the screen."""

_BLOCK = 256
"""Candidates whose screens are computed together (vectorised)."""

_PROBE_CHUNK = 16
"""Samples of a turn probe counted together (0.8 s at the 0.05 s step): one
vectorised loop, then an early exit if one of them is within r_s."""

_RINT_SHIFT = 6755399441055744.0
"""1.5 * 2^52: ``(x + s) - s`` is ``rint(x)`` (round half to even) for
0 <= x < 2^51, in two additions that the compiler vectorises (no fastmath)."""

_SCRATCH = threading.local()


def scratch(name: str, n: int, dtype: type = np.float64) -> np.ndarray:
    """A reusable work array of ``n`` elements (contents undefined), one per
    thread and name, grown as needed.

    For the selection's arrays that live only within one guidance call (goal
    distances, keys, bounds): tens of thousands of candidates make them
    megabytes, and a fresh allocation of that size costs its page faults on
    every call (about 800 per call at 10 threats, more than the compiled
    pass that fills them). Never for anything a decision returns.
    """
    store = _SCRATCH.__dict__
    buf = store.get(name)
    if buf is None or buf.shape[0] < n or buf.dtype != dtype:
        buf = np.empty(max(n, 1024), dtype=dtype)
        store[name] = buf
    return buf[:n]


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
    n = np.ascontiguousarray(n, dtype=np.float64)
    d1 = np.empty_like(n)
    d2 = np.empty_like(n)
    _basis_pass(n, d1, d2)
    return d1, d2


@njit(cache=True, inline="always")
def basis_of(x: float, y: float, z: float):
    """:func:`basis_components` of one unit vector: (d1 x, y, z, d2 x, y, z)."""
    s = math.copysign(1.0, z)
    a = -1.0 / (s + z)
    b = x * y * a
    return 1.0 + s * x * x * a, s * b, -s * x, b, s + y * y * a, -y


@njit(cache=True)
def _basis_pass(n, d1, d2) -> None:
    for k in range(n.shape[1]):
        d1[0, k], d1[1, k], d1[2, k], d2[0, k], d2[1, k], d2[2, k] = basis_of(
            n[0, k], n[1, k], n[2, k])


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
    q = max(quantum, top * (n + 1) / MAX_KEY)
    if math.isfinite(top) and score.dtype == np.float64:
        keys = np.empty(n, dtype=np.int64)
        if _keys_into(score, q, keys):
            return keys
    return np.rint(score / q).astype(np.int64) * n + np.arange(n, dtype=np.int64)


@njit(cache=True, error_model="numpy")
def _keys_into(score: np.ndarray, q: float, out: np.ndarray) -> bool:
    """``out = rint(score / q) * N + index`` in one vectorised pass (False, and
    ``out`` not usable, if some ``score / q`` is not in [0, 2^51): negative,
    not finite, or too large for the rint of :data:`_RINT_SHIFT`)."""
    n = score.size
    ok = True
    for i in range(n):
        key, valid = rank_key(score[i], q, n, i)
        out[i] = key
        ok &= valid
    return ok


@njit(cache=True, inline="always")
def rank_key(score: float, q: float, n: int, i: int):
    """Key ``rint(score / q) * n + i`` of candidate ``i`` of ``n`` and whether it
    is valid (``score / q`` in [0, 2^51), where the rint of :data:`_RINT_SHIFT`
    is exact)."""
    x = (score / q + _RINT_SHIFT) - _RINT_SHIFT
    valid = (x >= 0.0) & (x < 2.0**51)
    return np.int64(x if x < 2.0**51 else 0.0) * n + i, valid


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
def _row(o: np.ndarray):
    """Row ``o`` of the checker's obstacle table as a tuple of 16 floats."""
    return (o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], o[8], o[9], o[10], o[11], o[12],
            o[13], o[14], o[15])  # fmt: skip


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
    # The nearest sample: rint by the 1.5 * 2^52 shift (exact for 0 <= x < 2^51;
    # beyond it, still an integer, so still a sample), which vectorises.
    k = (t * (1.0 / step) + _RINT_SHIFT) - _RINT_SHIFT
    f = _horner(c0, c1, c2, c3, c4, min(max(k - 1.0, 0.0) * step, t_go))
    f = min(f, _horner(c0, c1, c2, c3, c4, min(k * step, t_go)))
    f = min(f, _horner(c0, c1, c2, c3, c4, min((k + 1.0) * step, t_go)))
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
def _screen(i: int, X, Y, Z, r, obs, v_avg, step, own: int) -> float:
    """Screen bound of candidate ``i``: the candidate's own obstacle ``own`` (-1:
    none) is screened first and its bound returned if it is <= 0 (a
    rejection); otherwise every obstacle is screened, and the bound is their
    least one."""
    w0, w1, w2, vv, t_go = _flight(X[i], Y[i], Z[i], r, v_avg)
    best = np.inf
    if own >= 0:
        best = _screen_one(obs[own], w0, w1, w2, vv, t_go, step)
        if best <= 0.0:
            return best
    for j in range(obs.shape[0]):
        if j != own:
            best = min(best, _screen_one(obs[j], w0, w1, w2, vv, t_go, step))
    return best


@njit(cache=True)
def _exact(i: int, X, Y, Z, r, obs, v_avg, step, stop: bool):
    """Exact clearance of candidate ``i`` over every obstacle and sample:
    ``(clearance, complete)``. With ``stop`` it ends at the first sample within
    an r_s, returning an upper bound <= 0 with ``complete`` False."""
    w0, w1, w2, vv, t_go = _flight(X[i], Y[i], Z[i], r, v_avg)
    best = np.inf
    for j in range(obs.shape[0]):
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
            out[m] = _exact(i, X, Y, Z, r, obs, v_avg, step, np.bool_(False))[0]
        else:
            own = source[i] if source.size else np.int64(-1)
            out[m] = _screen(i, X, Y, Z, r, obs, v_avg, step, own)
    return out


_PARTIAL, _SCREENED, _EXACT = 0, 1, 2
"""States of a visited candidate's bound: a screen stopped at its first
rejection, the full screen (possibly tightened by a stopped exact check), exact."""


@njit(cache=True)
def _visit(i, ub, X, Y, Z, r, obs, v_avg, step, source, bound, state, torder, thits, tq, turn,
           tobs, probe) -> bool:  # fmt: skip
    """Check candidate ``i``, which the screen passed with bound ``ub`` > 0 (the
    least screen value over every obstacle): whether its flight passes.

    The exact straight check, then (with a turn model, ``tobs`` not empty)
    its turning flight (:func:`_turn_one`). With ``probe`` the turn comes
    first, probed obstacle by obstacle in the order ``torder`` (decreasing
    turn rejections so far, ``thits``, which it updates) from the sample
    ``tq[0]`` where the last probe rejected (updated): most screen
    survivors pass the straight check in full (every sample) but the turn
    rejects them. The verdict is the same in either order; only a rejection's
    bound may differ (an upper bound <= 0 either way). Its upper bound on the
    clearance goes to ``bound[i]``, the bound's kind to ``state[i]``; without
    ``probe`` (the largest-clearance fallback may rank the rejected
    candidates) a candidate that passes the straight check gets its turn's
    exact least clearance, so that an ``_EXACT`` bound is exact."""
    bound[i] = ub
    state[i] = _SCREENED
    has_turn = tobs.shape[0] > 0
    if probe and has_turn:
        c, j = _turn_one(X[i], Y[i], Z[i], turn, tobs, v_avg, np.bool_(True), np.bool_(True),
                         torder, tq)  # fmt: skip
        bound[i] = min(ub, c)
        if c <= 0.0:
            _count_hit(j, thits, torder)
            return False
    cx, complete = _exact(i, X, Y, Z, r, obs, v_avg, step, np.bool_(True))
    bound[i] = min(bound[i], cx)
    if not complete:
        return False
    if not cx > 0.0:
        state[i] = _EXACT
        return False
    if has_turn and not probe:
        c, _ = _turn_one(X[i], Y[i], Z[i], turn, tobs, v_avg, np.bool_(False), np.bool_(False),
                         torder, tq)  # fmt: skip
        bound[i] = min(cx, c)
    state[i] = _EXACT
    return bound[i] > 0.0


@njit(cache=True)
def _count_hit(j, hits, order) -> None:
    """One more rejection by obstacle ``j``: ``hits[j] += 1``, ``order`` kept in
    decreasing ``hits`` (:func:`_by_hits`)."""
    hits[j] += 1
    _by_hits(order, hits)


@njit(cache=True)
def _by_hits(order, hits) -> None:
    """Sort ``order`` (obstacle indices) by decreasing ``hits``, in place; a
    stable insertion sort (ties keep their previous order), cheap for the few
    obstacles of a decision and for an order that is already nearly sorted."""
    for a in range(1, order.size):
        j = order[a]
        c = a
        while c > 0 and hits[order[c - 1]] < hits[j]:
            order[c] = order[c - 1]
            c -= 1
        order[c] = j


@njit(cache=True, error_model="numpy")
def _turn_one(px, py, pz, turn, tobs, v_avg, stop, probe, order, qhint):
    """Least clearance (m) of the turning flight to candidate ``(px, py, pz)``
    and the obstacle it comes from: ``(clearance, obstacle)``.

    ``turn`` = (r_now x, y, z, v_now x, y, z, accel, delay, step); ``tobs``
    rows (P, V, A, r_s) of the obstacles now (eq. 2 from now). The vehicle
    keeps ``v_now`` for ``delay``, then changes velocity at ``accel`` towards
    ``w = v_avg * unit(p - r_now)`` and holds it; sampled every ``step`` up to
    the straight time plus ``delay`` plus half the turn (see
    :class:`tubeavoid.guidance.tube_safe.TurnChecker`).

    With ``stop`` it returns as soon as a rejection is found (then an upper
    bound, <= 0). The samples go in time order, every obstacle at each. With
    ``probe`` (and ``stop``) a probe goes first: the obstacles one by one in
    the order ``order``, each counting its samples within r_s in vectorised
    chunks of :data:`_PROBE_CHUNK` samples, the chunk from sample ``qhint[0]``
    first (where the previous probe found its rejection; updated); the first
    chunk with such a sample rejects the flight, with the bound 0 (most rejections
    of the walk come from the obstacle that rejected the previous candidates,
    and often by a shallow dip that only a few samples see). Without a
    rejection the value is the minimum over all samples and obstacles. (No division
    here can be by zero: ``accel`` > 0 and the denominators are clamped, so
    the numpy error model, which lets the loops vectorise, changes no value.)"""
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
    best, arg = np.inf, -1
    if probe:
        # The chunk where the previous probe found its rejection goes first.
        qs = min(max(qhint[0], 1), n_k + 1)
        for a in range(n_obs):
            j = order[a]
            oc = _turn_row(tobs[j])
            for part in range(3):
                q_lo, q_hi = ((qs, min(qs + _PROBE_CHUNK, n_k + 1)) if part == 0 else
                              (1, qs) if part == 1 else (min(qs + _PROBE_CHUNK, n_k + 1), n_k + 1))
                for q0 in range(q_lo, q_hi, _PROBE_CHUNK):
                    # Samples within r_s, a chunk at a time: an integer sum
                    # vectorises (a float min does not); a rejection ends the probe.
                    n_in = 0
                    for q in range(q0, min(q0 + _PROBE_CHUNK, q_hi)):
                        t = q * step
                        c = _turn_clear(t, rx, ry, rz, vx, vy, vz, ex, ey, ez, T, delay, oc)
                        n_in += (c <= 0.0) & (t <= horizon)
                    if n_in > 0:
                        qhint[0] = q0
                        return 0.0, j
        # No rejection: the exact least clearance, in time order below.
    for q in range(1, n_k + 1):
        t = q * step
        if t > horizon:
            break
        c, j = _turn_sample(t, rx, ry, rz, vx, vy, vz, ex, ey, ez, T, delay, tobs, 0, n_obs)
        if c < best:
            best, arg = c, j
        if stop and best <= 0.0:
            return best, arg
    return best, arg


@njit(cache=True, inline="always")
def _turn_row(o: np.ndarray):
    """Row ``o`` of the turn's obstacle table (P, V, A, r_s) as a tuple of 10 floats."""
    return (o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], o[8], o[9])


@njit(cache=True, inline="always")
def _turn_clear(t, rx, ry, rz, vx, vy, vz, ex, ey, ez, T, delay, o):
    """Clearance (m) at time ``t`` (s) of the turn from the obstacle of row ``o``
    (an array row or :func:`_turn_row`'s tuple). Branch-free."""
    tt = max(t - delay, 0.0)
    ramp = tt * tt / (2.0 * max(T, 1e-12)) if tt <= T else tt - 0.5 * T
    x = rx + vx * t + ramp * ex
    y = ry + vy * t + ramp * ey
    z = rz + vz * t + ramp * ez
    h = 0.5 * t * t
    gx = x - (o[0] + o[3] * t + o[6] * h)
    gy = y - (o[1] + o[4] * t + o[7] * h)
    gz = z - (o[2] + o[5] * t + o[8] * h)
    return math.sqrt(gx * gx + gy * gy + gz * gz) - o[9]


@njit(cache=True)
def _turn_sample(t, rx, ry, rz, vx, vy, vz, ex, ey, ez, T, delay, tobs, j0, j1):
    """Least clearance (m) over obstacles ``j0 .. j1 - 1`` at time ``t`` (s) of the
    turn, and the obstacle it comes from."""
    best, arg = np.inf, -1
    for j in range(j0, j1):
        c = _turn_clear(t, rx, ry, rz, vx, vy, vz, ex, ey, ez, T, delay, tobs[j])
        if c < best:
            best, arg = c, j
    return best, arg


@njit(cache=True)
def _turn_many(idx, X, Y, Z, turn, tobs, v_avg) -> np.ndarray:
    out = np.empty(idx.size)
    order = np.arange(tobs.shape[0])
    qhint = np.ones(1, dtype=np.int64)
    for m in range(idx.size):
        i = idx[m]
        out[m] = _turn_one(X[i], Y[i], Z[i], turn, tobs, v_avg, np.bool_(False),
                           np.bool_(False), order, qhint)[0]  # fmt: skip
    return out


@njit(cache=True)
def _ranked_first_pass(
    sorted_keys, lo, hi, X, Y, Z, r, obs, v_avg, step, source, bound, state, turn, tobs, probe,
    record,
):  # fmt: skip
    """The first candidate of ranks ``lo .. hi - 1`` (``sorted_keys[lo:hi]``,
    sorted) whose flight passes: (rank, candidate), or (-1, -1). Keys end in
    the candidate index (``key % N``, N the size of ``sorted_keys``), so the
    sorted key values give the order. With ``record``, every candidate
    visited gets an upper bound on its clearance in ``bound`` and its kind in
    ``state`` (for the largest-clearance fallback); without it only those the
    screen passes do (scattered writes cost more than the screen). With a
    turn model (``tobs`` not empty, :func:`_turn_one`), a candidate must also pass
    its turning flight; its clearance is then the smaller of the two (for one
    the turn rejects, an upper bound <= 0: the largest-clearance fallback
    ranks those by it).

    Candidates are taken in blocks of consecutive ranks and screened as a
    cascade (:func:`_block_screen`): one obstacle at a time over the block's
    survivors, each pass a loop over contiguous arrays that the compiler
    vectorises. A screen bound <= 0 is a
    true rejection, so the block's first candidate (by rank) that passes the
    full check is among the cascade's survivors; those are then checked one
    by one in rank order (:func:`_visit`), exactly as without the cascade.
    The chosen candidate, its rank and its bound are the same; candidates of
    the block ranked after it may carry bounds the walk did not need."""
    n = sorted_keys.size
    n_obs = obs.shape[0]
    idx = np.empty(_BLOCK, dtype=np.int64)
    fl = np.empty((6, _BLOCK))  # per candidate: v_p (3), |v_p|^2, t_go, least screen value
    val = np.empty(_BLOCK)  # screen values of a pass
    alive = np.empty(_BLOCK, dtype=np.int64)
    hits = np.zeros(n_obs, dtype=np.int64)
    order = np.arange(n_obs)
    thits = np.zeros(tobs.shape[0], dtype=np.int64)
    torder = np.arange(tobs.shape[0])
    tq = np.ones(1, dtype=np.int64)
    for s0 in range(lo, hi, _BLOCK):
        b = min(hi, s0 + _BLOCK) - s0
        for m in range(b):
            idx[m] = sorted_keys[s0 + m] % n
        n_alive = _block_screen(idx, b, X, Y, Z, r, obs, v_avg, step, source, bound, state,
                                fl, val, alive, hits, order, record)  # fmt: skip
        for q in range(n_alive):
            m = alive[q]
            ok = _visit(idx[m], fl[5, q], X, Y, Z, r, obs, v_avg, step, source, bound, state,
                        torder, thits, tq, turn, tobs, probe)  # fmt: skip
            if ok:
                return s0 + m, idx[m]
    return -1, -1


@njit(cache=True, error_model="numpy")
def _block_screen(idx, b, X, Y, Z, r, obs, v_avg, step, source, bound, state, fl, val, alive,
                  hits, order, record) -> int:  # fmt: skip
    """Screen candidates ``idx[:b]`` as a cascade; their block positions that
    survive every obstacle's screen go to ``alive`` (in rank order), their
    least screen value to ``fl[5]`` (same order), and their number is returned.

    The obstacles are screened one at a time, in decreasing number of
    rejections so far (``hits``, over the walk), each over the survivors of
    the one before. The survivors' flights are kept compacted in ``fl``, so
    that each pass is a loop over contiguous arrays, and the compaction is
    branch-free. With ``record``, a rejected candidate's bound (<= 0) goes to
    ``bound`` with its kind: ``_SCREENED`` when its own obstacle rejected
    it, else ``_PARTIAL`` (a screen stopped at a rejection, completed by
    :func:`_complete_bounds` if the fallback needs it; a survivor's entries
    are written too, and overwritten by :func:`_visit`).
    (No division here can be by zero in practice, see :func:`_screen_one`; the
    numpy error model lets the loops vectorise and changes no value.)"""
    n_obs = obs.shape[0]
    for m in range(b):
        i = idx[m]
        w0, w1, w2, vv, t_go = _flight(X[i], Y[i], Z[i], r, v_avg)
        fl[0, m], fl[1, m], fl[2, m], fl[3, m], fl[4, m] = w0, w1, w2, vv, t_go
        fl[5, m] = np.inf
        alive[m] = m
    _by_hits(order, hits)  # the obstacle that rejected most so far first
    single = n_obs == 1
    n_alive = b
    for a in range(n_obs):
        if n_alive == 0:
            break
        j = order[a]
        oc = _row(obs[j])  # the row in registers: the loop below vectorises
        for q in range(n_alive):
            val[q] = _screen_one(oc, fl[0, q], fl[1, q], fl[2, q], fl[3, q], fl[4, q], step)
        kept = 0
        n_rej = 0
        if record:
            for q in range(n_alive):
                i = idx[alive[q]]
                own = source[i] if source.size else (np.int64(0) if single else np.int64(-1))
                bound[i] = val[q]
                state[i] = _SCREENED if own == j else _PARTIAL
        for q in range(n_alive):
            m = alive[q]
            v = val[q]
            alive[kept] = m
            for c in range(5):
                fl[c, kept] = fl[c, q]
            fl[5, kept] = min(fl[5, q], v)
            ok = v > 0.0
            kept += ok
            n_rej += not ok
        hits[j] += n_rej
        n_alive = kept
    return n_alive


@njit(cache=True)
def _complete_bounds(X, Y, Z, r, obs, v_avg, step, source, bound, state) -> None:
    """Full screens of the candidates whose screen stopped early."""
    for i in range(bound.size):
        if state[i] == _PARTIAL:
            own = source[i] if source.size else np.int64(-1)
            bound[i] = _screen(i, X, Y, Z, r, obs, v_avg, step, own)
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
            bound[i] = _exact(i, X, Y, Z, r, obs, v_avg, step, np.bool_(False))[0]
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

    The check and its screen are compiled (numba, cached); the selection's
    walk (:func:`first_passing`) screens blocks of ranked candidates and
    checks the survivors in rank order, so that it stops at the block of the
    first passing one.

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
    # Upper bounds on clearance, of the kind in `state`: the walk writes them for
    # every candidate it visits, and only visited ones are read (all of them
    # when none passes).
    bound = scratch("bound", n)
    state = scratch("state", n, np.int8)
    args = checker._args()
    turn, tobs = checker._turn
    # The turn of a candidate is probed before its exact straight check (a faster
    # rejection) unless the largest-clearance fallback may rank rejections by
    # their bounds.
    probe = not find_best
    # The ranks are sorted lazily, a chunk at a time (doubling): each chunk is
    # the smallest keys of the rest (an in-place partition), sorted, then walked.
    # Most walks stop in the first eighth.
    sorted_keys = scratch("sorted_keys", n, np.int64)
    np.copyto(sorted_keys, keys)
    walk = (*args, checker._source, bound, state, turn, tobs, probe)
    lo, size = 0, max(8 * _BLOCK, n // 8)
    while lo < n:
        hi = min(n, lo + size)
        if hi < n:
            sorted_keys[lo:].partition(hi - lo - 1)
        sorted_keys[lo:hi].sort()
        rank, i = _ranked_first_pass(sorted_keys, lo, hi, *walk, False)
        if rank >= 0:
            return SelectionResult(int(i), True, int(rank), float(bound[i]))
        lo, size = hi, 2 * size
    if not find_best:
        return SelectionResult(None, False, n, -np.inf)
    # Nothing passed: the walk again (now on the fully sorted keys), recording
    # every candidate's bound.
    _ranked_first_pass(sorted_keys, 0, n, *walk, True)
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
