"""Bounding spheres: enclosure, visible-cap centroid bias, sphere fit, rim fragments."""

from __future__ import annotations

import numpy as np
import pytest
from _synthetic_clouds import scan_spheres
from hypothesis import given, settings
from hypothesis import strategies as st

from tubeavoid.perception import (
    bounding_sphere,
    bounding_spheres,
    cluster_points,
    fit_sphere,
    group_by_label,
    surface_fragment_groups,
)

# Float rounding between the radius computation and the test's own norm.
ROUND = 1e-12


def _max_dist(points, center):
    return float(np.max(np.linalg.norm(points - center, axis=1)))


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 80),
    seed=st.integers(0, 2**32 - 1),
    margin=st.floats(0.0, 5.0),
    kind=st.sampled_from(["random", "cap", "noisy_cap", "duplicates"]),
    method=st.sampled_from(["fit", "centroid"]),
)
def test_sphere_encloses_points_plus_margin(n, seed, margin, kind, method):
    rng = np.random.default_rng(seed)
    if kind == "random":
        pts = rng.normal(0.0, rng.uniform(0.01, 3.0), (n, 3)) + rng.uniform(-20, 20, 3)
    elif kind == "duplicates":
        pts = np.repeat(rng.uniform(-5, 5, (1, 3)), n, axis=0)
    else:
        c = rng.uniform(-10, 10, 3)
        u = rng.normal(size=(n, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        u[u[:, 0] > 0, 0] *= -1.0  # one hemisphere: a cap
        r = rng.uniform(0.3, 3.0)
        pts = c + r * u
        if kind == "noisy_cap":
            pts = pts + rng.normal(0, 0.03, pts.shape)
    s = bounding_sphere(pts, margin, method=method)
    assert s.radius >= _max_dist(pts, s.center) + margin - ROUND
    assert s.n_points == n
    if s.method == "fit":
        assert s.radius >= s.fit_radius + margin


def test_batch_encloses_every_cluster():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-5, 5, (500, 3))
    labels = rng.integers(-1, 7, 500)
    labels[:7] = np.arange(7)
    spheres = bounding_spheres(pts, labels, 2.0)
    assert len(spheres) == 7
    for k, s in enumerate(spheres):
        member = pts[labels == k]
        assert s.n_points == member.shape[0]
        assert s.radius >= _max_dist(member, s.center) + 2.0 - ROUND
        assert np.allclose(s.centroid, member.mean(axis=0))


# Documented in tubeavoid.perception.bounding: centroid bias toward the sensor,
# in radii, for a 0.5-degree scan.
CAP_BIAS = [(1.5, 0.93), (2.5, 0.84), (5.0, 0.76), (9.5, 0.72)]


@pytest.mark.parametrize(("range_in_radii", "bias_in_radii"), CAP_BIAS)
def test_visible_cap_centroid_bias_and_fit(range_in_radii, bias_in_radii):
    radius = 2.0
    for az in (0.1, 1.3, 2.9):
        u = np.array([np.cos(az), np.sin(az), 0.15])
        u /= np.linalg.norm(u)
        truth = range_in_radii * radius * u
        pts, _ = scan_spheres(np.zeros(3), truth[None], [radius], res_deg=0.5)
        cen = bounding_sphere(pts, 2.0, np.zeros(3), method="centroid")
        err = truth - cen.center
        # The centroid sits in front of the centre, along the line of sight.
        assert (err @ u) / radius == pytest.approx(bias_in_radii, abs=0.015)
        assert np.linalg.norm(err - (err @ u) * u) < 0.03 * radius
        # Never beyond the far-field limit 2R/3 of a cap seen with parallel rays.
        assert (err @ u) / radius > 2.0 / 3.0
        fit = bounding_sphere(pts, 2.0, np.zeros(3))
        assert fit.method == "fit"
        assert np.linalg.norm(fit.center - truth) < 1e-9
        assert fit.fit_radius == pytest.approx(radius, abs=1e-9)
        assert fit.radius == pytest.approx(radius + 2.0, abs=1e-9)


def test_centroid_radius_grows_as_more_surface_is_seen():
    """The paper's note: entering the 20 m range, more of the cap is returned."""
    radius = 1.5
    u = np.array([1.0, 0.2, 0.0]) / np.linalg.norm([1.0, 0.2, 0.0])
    r_s = []
    for dist in (21.45, 21.2, 20.8, 20.4, 20.0, 19.0):
        pts, _ = scan_spheres(np.zeros(3), (dist * u)[None], [radius])
        r_s.append(bounding_sphere(pts, 2.0, np.zeros(3), method="centroid").radius)
    assert np.all(np.diff(r_s) > 0.0)
    # From a sliver (0.05 m deep) to the whole visible cap: 0.36 R to 1.12 R.
    assert r_s[0] - 2.0 < 0.4 * radius
    assert r_s[-1] - 2.0 > 1.1 * radius


def test_fit_with_range_noise():
    rng = np.random.default_rng(11)
    truth = np.array([6.0, 0.5, 0.3])
    pts, _ = scan_spheres(np.zeros(3), truth[None], [2.0], noise_std_m=0.02, rng=rng)
    s = bounding_sphere(pts, 2.0, np.zeros(3))
    assert s.method == "fit"
    assert np.linalg.norm(s.center - truth) < 0.015
    assert abs(s.fit_radius - 2.0) < 0.015
    assert 0.01 < s.fit_rms_m < 0.02


def test_fit_rejected_when_not_a_sphere_or_degenerate():
    rng = np.random.default_rng(5)
    # Two touching spheres seen as one cluster: residuals far above tolerance.
    pts, _ = scan_spheres(np.zeros(3), np.array([[8.0, -1.0, 0.0], [8.0, 1.0, 0.0]]), [1.0, 1.0])
    assert cluster_points(pts).max() == 0
    assert bounding_sphere(pts, 2.0, np.zeros(3)).method == "centroid"
    # Coplanar points: no fit.
    flat = np.column_stack([rng.uniform(0, 1, 50), rng.uniform(0, 1, 50), np.zeros(50)])
    assert fit_sphere(flat) is None
    assert bounding_sphere(flat).method == "centroid"
    # Too few points for the fit.
    few, _ = scan_spheres(np.zeros(3), np.array([[20.95, 0.0, 0.0]]), [1.0])
    assert 0 < few.shape[0] < 10
    assert bounding_sphere(few, 2.0, np.zeros(3)).method == "centroid"


def test_fit_rejected_when_centre_on_sensor_side():
    """Points on the far (concave) side of a sphere as seen from the sensor."""
    c = np.array([10.0, 0.0, 0.0])
    rng = np.random.default_rng(2)
    u = rng.normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    back = c + 2.0 * u[u[:, 0] > 0.3]
    assert bounding_sphere(back, 2.0).method == "fit"
    assert bounding_sphere(back, 2.0, np.zeros(3)).method == "centroid"


def test_rim_fragments_merged_into_their_sphere():
    """Grazing rim returns split off by single linkage lie on the fitted sphere."""
    truth = np.array([[19.0, 0.3, 0.2], [14.0, 6.0, 0.0]])
    pts, hit = scan_spheres(np.zeros(3), truth, [2.0, 1.0])
    labels = cluster_points(pts)
    n_clusters = labels.max() + 1
    assert n_clusters >= 4  # the scan does fragment
    groups = [pts[labels == k] for k in range(n_clusters)]
    spheres = bounding_spheres(pts, labels, 2.0, np.zeros(3))
    merged = surface_fragment_groups(groups, spheres)
    assert len(merged) == 2
    for members in merged:
        owners = np.unique(np.concatenate([hit[labels == k] for k in members]))
        assert owners.size == 1
    assert sorted(i for m in merged for i in m) == list(range(n_clusters))


def test_gram_moments_are_the_sums_of_their_definition():
    """The few-group moments (sequential sums, compiled) against exact sums
    (math.fsum) of q, q q^T, q |q|^2, |q|^2 and |q|^4, q = p - ref."""
    import math

    from tubeavoid.perception.bounding import _gram_moments

    rng = np.random.default_rng(9)
    sizes = np.array([1, 5, 333, 20000])
    P = rng.normal(size=(int(sizes.sum()), 3)) * 2.0 + np.array([12.0, -3.0, 1.0])
    starts = np.concatenate([[0], np.cumsum(sizes[:-1])])
    ref = P[starts]
    s1, s2, sqb, sb, sbb = _gram_moments(P, ref, starts)
    for k, (lo, n) in enumerate(zip(starts, sizes, strict=True)):
        q = P[lo : lo + n] - ref[k]
        b = (q * q).sum(axis=1)
        exact = [math.fsum(v) for v in (q[:, 0], q[:, 1], q[:, 2], b, b * b)]
        np.testing.assert_allclose(s1[k], exact[:3], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose([sb[k], sbb[k]], exact[3:], rtol=1e-12, atol=1e-12)
        for a in range(3):
            np.testing.assert_allclose(sqb[k, a], math.fsum(q[:, a] * b), rtol=1e-12, atol=1e-12)
            for c in range(3):
                want = math.fsum(q[:, a] * q[:, c])
                np.testing.assert_allclose(s2[k, a, c], want, rtol=1e-12, atol=1e-12)
                assert s2[k, a, c] == s2[k, c, a]


def test_fits_of_three_caps_recover_the_true_spheres():
    """Three caps of one scan, each labelled by the sphere it lies on: the fits
    recover the true centres and radii (the moments' rounding is far below)."""
    centers = np.array([[6.0, 1.0, 3.0], [-4.0, 5.0, -2.0], [2.0, -7.0, 1.0]])
    radii = np.array([2.9, 1.5, 2.0])
    pts, hit = scan_spheres(np.zeros(3), centers, radii, res_deg=0.5)
    labels = hit.astype(np.int64)
    fits = bounding_spheres(pts, labels, 2.0, np.zeros(3))
    assert [s.method for s in fits] == ["fit"] * 3
    for a, c, r in zip(fits, centers, radii, strict=True):
        assert np.allclose(a.center, c, atol=1e-9) and abs(a.fit_radius - r) < 1e-9


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 30), st.booleans())
def test_group_by_label_is_a_stable_sort_by_label(seed, n_labels, sparse):
    """The compiled counting sort (and the comparison sort for labels far above
    N) give the stable order by label, rows labelled -1 dropped, absent labels
    skipped in the group numbers."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 400))
    labels = rng.integers(-1, n_labels, n) * (10**7 if sparse else 1)
    labels[labels < 0] = -1
    pts = rng.normal(size=(n, 3))
    P, starts, g = group_by_label(pts, labels)
    keep = np.flatnonzero(labels >= 0)
    order = keep[np.argsort(labels[keep], kind="stable")]
    assert np.array_equal(P, pts[order])
    lab = labels[order]
    assert np.array_equal(starts, np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])[: len(starts)])
    assert np.array_equal(g, np.unique(lab, return_inverse=True)[1].ravel())
    assert starts.size == np.unique(lab).size


def test_fit_distances_equal_their_numpy_formula_bit_for_bit():
    from tubeavoid.perception.bounding import _fit_distances

    rng = np.random.default_rng(4)
    sizes = np.array([1, 7, 129, 3000, 257])
    P = rng.normal(size=(int(sizes.sum()), 3)) * 3.0 + 10.0
    starts = np.concatenate([[0], np.cumsum(sizes[:-1])])
    g = np.repeat(np.arange(sizes.size), sizes)
    centers = rng.normal(size=(sizes.size, 3)) + 10.0
    radius = rng.uniform(1.0, 4.0, sizes.size)
    dist, rms = _fit_distances(P, centers, radius, g, starts)
    d = P - centers[g]
    want = np.sqrt(np.einsum("ij,ij->i", d, d))
    geo = want - radius[g]
    np.testing.assert_array_equal(dist, want)
    np.testing.assert_array_equal(rms, np.sqrt(np.add.reduceat(geo * geo, starts) / sizes))
    assert rms[0] == abs(want[0] - radius[0])  # one point: its own residual


def _fit_groups_numpy(P, starts, g):
    """The numpy formulation of the fits' per-group algebra (before it was
    compiled), term for term, as the reference of the compiled kernels."""
    from tubeavoid.perception import bounding as b

    n = np.diff(np.append(starts, P.shape[0])).astype(np.float64)
    ref = P[starts]
    s1, s2, sqb, sb, sbb = b._gram_moments(P, ref, starts)
    centroid = ref + s1 / n[:, None]
    M = np.empty((starts.size, 4, 4))
    M[:, :3, :3] = 4.0 * s2
    M[:, :3, 3] = M[:, 3, :3] = 2.0 * s1
    M[:, 3, 3] = n
    rhs = np.concatenate([2.0 * sqb, sb[:, None]], axis=1)
    scatter = s2 - s1[:, :, None] * s1[:, None, :] / n[:, None, None]
    ev = np.linalg.eigvalsh(scatter)
    valid = (n >= 5) & (ev[:, 0] > b._DEGENERATE_SPREAD * np.maximum(ev[:, 2], 1e-300))
    M[~valid] = np.eye(4)
    rhs[~valid] = 0.0
    M_inv = np.linalg.inv(M)
    sol = np.einsum("kij,kj->ki", M_inv, rhs)
    c_rel, kk = sol[:, :3], sol[:, 3]
    r2 = kk + np.einsum("ki,ki->k", c_rel, c_rel)
    valid &= np.isfinite(r2) & (r2 > 0.0)
    radius = np.sqrt(np.where(valid, r2, 1.0))
    center = ref + c_rel
    rss = (
        4.0 * np.einsum("ki,kij,kj->k", c_rel, s2, c_rel)
        + n * kk * kk
        + sbb
        + 4.0 * kk * np.einsum("ki,ki->k", c_rel, s1)
        - 4.0 * np.einsum("ki,ki->k", c_rel, sqb)
        - 2.0 * kk * sb
    )
    s2_res = np.maximum(rss, 0.0) / np.maximum(n - 4.0, 1.0)
    center_std = np.sqrt(np.maximum(s2_res * np.trace(M_inv[:, :3, :3], axis1=1, axis2=2), 0.0))
    d = P - center[g]
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    geo = dist - radius[g]
    rms = np.sqrt(np.add.reduceat(geo * geo, starts) / n)
    return valid, center, radius, rms, center_std, dist, centroid


@pytest.mark.parametrize("n_groups", [1, 3, 16, 17, 40])
def test_compiled_fit_algebra_equals_the_numpy_formulation_bit_for_bit(n_groups):
    from tubeavoid.perception.bounding import _fit_groups

    rng = np.random.default_rng(n_groups)
    sets = []
    for k in range(n_groups):
        m = int(rng.integers(1, 300))
        u = rng.normal(size=(m, 3))
        u /= np.linalg.norm(u, axis=1)[:, None]
        radius = rng.uniform(0.3, 4.0)
        pts = rng.uniform(-30.0, 30.0, 3) + radius * u + rng.normal(0.0, 0.01, (m, 3))
        if k == 1:
            pts[:, 2] = 1.5  # coplanar: no fit
        sets.append(pts)
    labels = np.concatenate([np.full(s.shape[0], k) for k, s in enumerate(sets)])
    perm = rng.permutation(labels.size)
    P, starts, g = group_by_label(np.concatenate(sets)[perm], labels[perm])
    got = _fit_groups(P, starts, g)
    want = _fit_groups_numpy(P, starts, g)
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)
    valid, radius = got[0], got[2]
    assert (n_groups == 1 or not valid[1]) and valid.sum() >= max(1, n_groups - 1 - n_groups // 5)
    fitted = np.flatnonzero(valid & (np.diff(np.append(starts, P.shape[0])) >= 30))
    assert np.all(radius[fitted] > 0.25) and np.all(radius[fitted] < 4.2)


def test_on_shell_is_the_numpy_surface_test():
    from tubeavoid.perception.bounding import _on_shell

    rng = np.random.default_rng(8)
    u = rng.normal(size=(500, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    c = np.array([10.0, -4.0, 2.0])
    for noise, tol in ((0.01, 0.05), (0.03, 0.05), (0.0, 1e-12), (0.2, 0.05)):
        pts = c + (2.0 + rng.normal(0.0, noise, (500, 1))) * u
        d = pts - c
        want = bool(np.all(np.abs(np.sqrt(np.einsum("ij,ij->i", d, d)) - 2.0) <= tol))
        assert _on_shell(pts, c, 2.0, tol) is want
    # 0.01 m noise lies within 0.05 m (5 sigma), 0.2 m does not.
    pts = c + (2.0 + rng.normal(0.0, 0.01, (500, 1))) * u
    assert _on_shell(pts, c, 2.0, 0.05)
    assert not _on_shell(np.vstack([pts, c + 2.2 * u[:1]]), c, 2.0, 0.05)
