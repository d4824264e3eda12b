"""The compiled sums add in numpy's order: bit for bit numpy's results."""

import numpy as np

from tubeavoid.perception.numpy_order import centred, pairwise_sum, reduceat_sum

SIZES = (1, 2, 7, 8, 9, 127, 128, 129, 255, 256, 1000, 8191, 8192, 8193, 40001)


def _values(rng, n):
    # Magnitudes over six decades: any change of order changes the rounding.
    return rng.normal(size=n) * 10.0 ** rng.uniform(-3.0, 3.0, n)


def test_pairwise_sum_is_numpy_sum_bit_for_bit():
    rng = np.random.default_rng(0)
    assert pairwise_sum(np.ones(4), 1, 0) == 0.0
    n_differ_seq = 0
    for n in SIZES:
        a = _values(rng, n + 5)
        assert pairwise_sum(a, 3, n) == np.sum(a[3 : 3 + n])
        n_differ_seq += float(np.cumsum(a[3 : 3 + n])[-1]) != np.sum(a[3 : 3 + n])
    assert pairwise_sum(np.arange(1.0, 301.0), 0, 300) == 45150.0
    # Not a plain running sum: the order matters on these values.
    assert n_differ_seq >= 5


def test_reduceat_sum_is_numpy_reduceat_bit_for_bit():
    rng = np.random.default_rng(1)
    sizes = np.array(SIZES)
    x = _values(rng, int(sizes.sum())) ** 2
    starts = np.concatenate([[0], np.cumsum(sizes[:-1])])
    want = np.add.reduceat(x, starts)
    got = np.array([reduceat_sum(x, s, n) for s, n in zip(starts, sizes, strict=True)])
    np.testing.assert_array_equal(got, want)
    pw = np.array([pairwise_sum(x, s, n) for s, n in zip(starts, sizes, strict=True)])
    assert np.count_nonzero(pw != want) >= 3  # reduceat is not np.sum per run


def test_centred_is_numpy_mean_axis0_bit_for_bit():
    rng = np.random.default_rng(2)
    for n in SIZES:
        p = rng.normal(size=(n, 3)) * 10.0 + np.array([30.0, -20.0, 5.0])
        d, m = centred(p)
        np.testing.assert_array_equal(m, p.mean(axis=0))
        np.testing.assert_array_equal(d, p - p.mean(axis=0))
    d, m = centred(np.array([[1.0, 2.0, 3.0], [3.0, 6.0, 9.0]]))
    np.testing.assert_array_equal(m, [2.0, 4.0, 6.0])
    np.testing.assert_array_equal(d, [[-1.0, -2.0, -3.0], [1.0, 2.0, 3.0]])
