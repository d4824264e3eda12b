"""Candidate ranking, the pruning check (eqs. 12-14), fallbacks.

Shared by the bounding tube (:mod:`tubeavoid.guidance.tube`) and the cone
baseline (:mod:`tubeavoid.guidance.cone`). All vectors NED world frame, SI.

Ranking is a total order so that the same input always gives the same
output: a score (d_s of eq. 11 for the tube, an angle for the cone) is
rounded to a fixed quantum and ties go to the lowest candidate index
(generation order).

The pruning of Table 1 walks the ranked list and returns the first candidate
whose flight passes the check. It is done lazily and exactly:

* the 4096 best keys are extracted with a partition and sorted; the rest
  is sorted only if none of them passes;
* blocks of 2048 ranked candidates are screened: the squared distance to an
  obstacle along the flight is a quartic in time, and it is evaluated at the
  three check samples nearest its closest approach (the linearised one,
  refined by a Newton step). Those samples belong to the check's own sample
  set, so a screened-out candidate is a true rejection. The candidate's own
  obstacle is screened first, the others only for the survivors;
* the survivors are then checked on every sample, in rank order, in small
  groups, until one passes.

Typically thousands of candidates (the goal side of a tube) are rejected
before the first pass; the screen makes each rejection cost a few dozen
arithmetic operations instead of a hundred samples per obstacle.

Internally candidate arrays are component-major, shape (3, N): numpy is
several times faster on contiguous rows than on (N, 3) with a tiny last axis.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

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

_SCREEN_BLOCK = 2048
"""Candidates screened per vectorised call (a sorted chunk is screened block by
block, so a large last chunk is not screened beyond the first pass)."""

_NEWTON_STEPS = 1
"""Newton steps from the linearised closest approach in the screen."""

_OFFSETS = np.array([-1.0, 0.0, 1.0])
"""Grid offsets of the screen's samples around the estimated closest approach."""

_ELEMENT_BUDGET = 300_000
"""Largest (obstacles x candidates x samples) block evaluated at once: bounds
the temporaries of one vectorised full check to a few MB."""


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
    return np.rint(score / q).astype(np.int64) * n + np.arange(n, dtype=np.int64)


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


def _horner(c0, c1, c2, c3, c4, t):
    """``c0 + c1 t + c2 t^2 + c3 t^3 + c4 t^4`` (broadcasting)."""
    q = c4 * t + c3
    q *= t
    q += c2
    q *= t
    q += c1
    q *= t
    q += c0
    return q


class FlightChecker:
    """The pruning check of eqs. (12)-(14) for straight flights to candidates.

    For candidate ``p`` the UAV flies from ``r`` with
    ``v_p = v_avg * unit(p - r)`` (eq. 14) for ``t_go = |p - r| / v_avg``
    (eqs. 12-13); each obstacle follows eq. (2). The squared distance is the
    quartic ``|D + t W - t^2 A / 2|^2`` with ``D = r - P``, ``W = v_p - V``.
    The samples are ``0, step, 2 step, ...`` up to ``t_go`` plus ``t_go``
    itself; a flight passes iff every sample is farther than r_s from every
    obstacle (the paper rejects on ``distance <= r_s``).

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
        self.X, self.Y, self.Z = (np.ascontiguousarray(c) for c in cand)
        self.P, self.V, self.A, self.R = P, V, A, R
        self.r, self.v_avg, self.step = r, float(v_avg), float(step)
        self.source = source
        self.D = r - P  # (n, 3)
        self.c0 = (self.D * self.D).sum(axis=1)  # (n,)
        self.c4 = 0.25 * (A * A).sum(axis=1)
        self.VV = (V * V).sum(axis=1)
        self.DA = (self.D * A).sum(axis=1)
        self.DV = (self.D * V).sum(axis=1)
        self.VA = (V * A).sum(axis=1)

    def _flight(self, idx: np.ndarray):
        """Velocity v_p (3, b), |v_p|^2 (b,) and t_go (b,) of candidates ``idx``."""
        d = np.empty((3, idx.shape[0]))
        for k, comp in enumerate((self.X, self.Y, self.Z)):
            np.subtract(comp.take(idx), self.r[k], out=d[k])
        lp = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])  # eq. (12)
        t_go = lp / self.v_avg  # eq. (13)
        scale = np.divide(self.v_avg, lp, out=np.zeros_like(lp), where=lp > 0.0)
        vp = d * scale  # eq. (14)
        vv = np.where(lp > 0.0, self.v_avg * self.v_avg, 0.0)
        return vp, vv, t_go

    def _coefficients(self, vp, vv):
        """Quartic coefficients c1, c2, c3 against every obstacle, each (n, b)."""
        dvp, vvp, avp = self.D @ vp, self.V @ vp, self.A @ vp
        c1 = 2.0 * (dvp - self.DV[:, None])
        c2 = vv[None, :] - 2.0 * vvp + (self.VV - self.DA)[:, None]
        c3 = self.VA[:, None] - avp
        return c1, c2, c3

    def _own_coefficients(self, vp, vv, own):
        """Quartic coefficients c1, c2, c3 against obstacle ``own[i]`` only, each (b,)."""
        flat = own * vp.shape[1] + np.arange(vp.shape[1])
        dvp = (self.D @ vp).ravel().take(flat)
        vvp = (self.V @ vp).ravel().take(flat)
        avp = (self.A @ vp).ravel().take(flat)
        c1 = 2.0 * (dvp - self.DV.take(own))
        c2 = vv - 2.0 * vvp + (self.VV - self.DA).take(own)
        c3 = self.VA.take(own) - avp
        return c1, c2, c3

    def _bound(self, c0, c1, c2, c3, c4, da, radius, t_go):
        """Clearance at the check samples around the closest approach (broadcasting).

        The squared distance is ``f(t) = c0 + c1 t + c2 t^2 + c3 t^3 + c4 t^4``;
        ``da = D . A`` so that ``c2 + da = |W|^2``. Written with in-place
        operations: on blocks of a few thousand candidates the cost is the
        number of numpy calls.
        """
        # Closest approach of the linearised motion D + t W (W = 0 gives c1 = 0, t = 0).
        ww = c2 + da
        ww += 1e-300
        t = c1 * -0.5
        t /= ww
        np.maximum(t, 0.0, out=t)
        np.minimum(t, t_go, out=t)
        # Newton on f'(t) / 2 towards the closest approach of the quartic, only where f is
        # convex (f'' > 0) so that the step heads for a minimum.
        c4x2, c3x15, c4x6, c3x3, c1h = 2.0 * c4, 1.5 * c3, 6.0 * c4, 3.0 * c3, 0.5 * c1
        for _ in range(_NEWTON_STEPS):
            g = c4x2 * t
            g += c3x15
            g *= t
            g += c2
            g *= t
            g += c1h
            dg = c4x6 * t
            dg += c3x3
            dg *= t
            dg += c2
            convex = dg > 1e-12
            np.maximum(dg, 1e-12, out=dg)
            g /= dg
            g *= convex
            t -= g
            np.maximum(t, 0.0, out=t)
            np.minimum(t, t_go, out=t)
        # The three grid samples nearest t (a sample past t_go is t_go itself), stacked.
        t *= 1.0 / self.step
        np.rint(t, out=t)
        tk = t[None] + _OFFSETS.reshape((3,) + (1,) * t.ndim)
        np.maximum(tk, 0.0, out=tk)
        tk *= self.step
        np.minimum(tk, t_go, out=tk)
        f = _horner(c0, c1, c2, c3, c4, tk).min(axis=0)
        np.maximum(f, 0.0, out=f)
        np.sqrt(f, out=f)
        f -= radius
        return f

    def screen(self, idx: np.ndarray) -> np.ndarray:
        """Upper bound on each candidate's clearance from a few check samples, m.

        For each obstacle the samples are the three grid points nearest the
        closest approach (the linearised one refined by Newton steps on the
        quartic's derivative, clipped to [0, t_go]). They are members of the
        full sample set, so a bound <= 0 is a true rejection. The candidate's
        own obstacle (``source``) is screened first and the others only for
        the survivors: most rejections come from the candidate's own tube.
        """
        vp, vv, t_go = self._flight(idx)
        n = self.P.shape[0]
        if self.source is None or n == 1:
            c1, c2, c3 = self._coefficients(vp, vv)
            return self._bound(
                self.c0[:, None], c1, c2, c3, self.c4[:, None], self.DA[:, None],
                self.R[:, None], t_go[None, :],
            ).min(axis=0)
        own = self.source[idx]
        c1, c2, c3 = self._own_coefficients(vp, vv, own)
        bound = self._bound(
            self.c0[own], c1, c2, c3, self.c4[own], self.DA[own], self.R[own], t_go
        )
        alive = np.flatnonzero(bound > 0.0)
        if alive.size:
            c1, c2, c3 = self._coefficients(vp[:, alive], vv[alive])
            others = self._bound(
                self.c0[:, None], c1, c2, c3, self.c4[:, None], self.DA[:, None],
                self.R[:, None], t_go[None, alive],
            ).min(axis=0)
            bound[alive] = np.minimum(bound[alive], others)
        return bound

    def clearance(self, idx: np.ndarray) -> np.ndarray:
        """Exact minimum clearance over all check samples and obstacles, m.

        Returns
        -------
        ndarray, shape (len(idx),)
            ``min (distance - r_s)``; the flight passes iff it is > 0.
        """
        m, n = idx.shape[0], self.P.shape[0]
        if m == 0 or n == 0:
            return np.full(m, np.inf)
        vp, vv, t_go = self._flight(idx)
        c1, c2, c3 = self._coefficients(vp, vv)
        out = np.empty(m)
        i = 0
        while i < m:
            s_max = int(np.floor(t_go[i:].max() / self.step)) + 2
            j = min(m, i + max(1, _ELEMENT_BUDGET // (n * s_max)))
            s_max = int(np.floor(t_go[i:j].max() / self.step)) + 2
            # Samples beyond a candidate's t_go collapse onto t_go: that adds the end point.
            t = np.minimum(np.arange(s_max) * self.step, t_go[i:j, None])[None, :, :]
            q = _horner(
                self.c0[:, None, None], c1[:, i:j, None], c2[:, i:j, None], c3[:, i:j, None],
                self.c4[:, None, None], t,
            )
            dmin = np.sqrt(np.maximum(q.min(axis=2), 0.0))  # (n, b)
            out[i:j] = (dmin - self.R[:, None]).min(axis=0)
            i = j
        return out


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
    keys: np.ndarray, checker: FlightChecker, find_best: bool = True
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
    bound = np.full(n, np.inf)  # upper bounds on clearance; exact where `exact`
    exact = np.zeros(n, dtype=bool)
    for chunk_start, chunk in iter_ranked_chunks(keys):
        for off in range(0, chunk.size, _SCREEN_BLOCK):
            start, idx = chunk_start + off, chunk[off : off + _SCREEN_BLOCK]
            ub = checker.screen(idx)
            bound[idx] = ub
            survivors = np.flatnonzero(ub > 0.0)  # positions within idx
            pos, group = 0, 8
            while pos < survivors.size:
                sel = survivors[pos : pos + group]
                clear = checker.clearance(idx[sel])
                bound[idx[sel]] = clear
                exact[idx[sel]] = True
                ok = clear > 0.0
                if ok.any():
                    k = int(np.argmax(ok))
                    return SelectionResult(
                        int(idx[sel[k]]), True, start + int(sel[k]), float(clear[k])
                    )
                pos, group = pos + group, group * 2
    if not find_best:
        return SelectionResult(None, False, n, -np.inf)
    # Nothing passed: exact maximum of the clearance, visiting by decreasing bound
    # (bounds are >= exact values, so nothing within the tie tolerance is missed).
    order = np.lexsort((keys, -bound))
    top = -np.inf
    pos, group = 0, 64
    while pos < n and bound[order[pos]] >= top - CLEARANCE_TIE_M:
        sel = order[pos : pos + group]
        todo = sel[~exact[sel]]
        if todo.size:
            bound[todo] = checker.clearance(todo)
            exact[todo] = True
        top = max(top, float(bound[sel].max()))
        pos, group = pos + group, group * 2
    seen = order[:pos]
    ties = seen[bound[seen] >= top - CLEARANCE_TIE_M]
    best = int(ties[np.argmin(keys[ties])])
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
