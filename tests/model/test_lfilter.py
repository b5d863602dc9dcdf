"""The model's native filter is scipy.signal.lfilter bit for bit (the searches must see the same
numbers to make the same choices), and refuses what it cannot filter."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter as scipy_lfilter

from phaserkit.model.lfilter import lfilter
from phaserkit.model.structure import lowpass1


def _case(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    m = int(rng.integers(2, 9))  # up to order 7: the constant-length loops and the general one
    nb = int(rng.integers(1, m + 1))
    na = m if rng.random() < 0.6 else int(rng.integers(2, m + 1))
    b = rng.normal(size=nb)
    a = np.concatenate([[rng.uniform(0.5, 2.0) * rng.choice([-1.0, 1.0])], 0.3 * rng.normal(size=na - 1)])
    rows, n = int(rng.integers(1, 12)), int(rng.integers(1, 700))
    x = rng.normal(size=(rows, n)) * 10.0 ** rng.uniform(-6, 6)
    return b, a, x, bool(rng.random() < 0.5)


def test_rows_are_scipys_lfilter_bit_for_bit() -> None:
    rng = np.random.default_rng(19)
    for _ in range(150):
        b, a, x, with_zi = _case(rng)
        if with_zi:
            zi = rng.normal(size=(x.shape[0], max(b.size, a.size) - 1))
            want = scipy_lfilter(b, a, x, axis=-1, zi=zi)[0]
            got = lfilter(b, a, x, zi=zi)
        else:
            want, got = scipy_lfilter(b, a, x, axis=-1), lfilter(b, a, x)
        np.testing.assert_array_equal(got, want)
    # 1-D, and the one-coefficient case scipy convolves
    x1 = rng.normal(size=1000)
    np.testing.assert_array_equal(lfilter([0.3], [1.0, -0.9], x1, zi=[0.1]), scipy_lfilter([0.3], [1.0, -0.9], x1, zi=[0.1])[0])
    np.testing.assert_array_equal(lfilter([1.0], [1.0], x1), scipy_lfilter([1.0], [1.0], x1))


def test_lowpass1_along_axis_0_as_before() -> None:
    x = np.random.default_rng(3).normal(size=(500, 3))
    a = np.exp(-1.0 / (0.01 * 1000.0))
    for v in (x, x[:, 0]):
        want = scipy_lfilter([1.0 - a], [1.0, -a], v, axis=0, zi=a * np.asarray(v[0])[None, ...])[0]
        np.testing.assert_array_equal(lowpass1(v, 0.01, 1000.0), want)


@pytest.mark.parametrize(
    "args, match",
    [
        (([], [1.0, 0.5], np.ones(4)), "b"),
        (([1.0], [0.0, 0.5], np.ones(4)), r"a\[0\]"),
        (([1.0], [1.0, np.nan], np.ones(4)), r"a\[1\]"),
        (([1.0], [1.0, 0.5], np.array([1.0, np.inf])), r"x\[1\]"),
        (([1.0, 2.0], [1.0], np.ones(4)), "FIR"),
    ],
)
def test_bad_arguments_raise_naming_them(args: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        lfilter(*args)


def test_a_state_of_the_wrong_shape_is_refused() -> None:
    from phaserkit import _native

    with pytest.raises(ValueError, match="zi"):
        _native.lfilter_rows(np.ones(1), np.array([1.0, -0.5, 0.1]), np.ones((2, 5)), np.ones((2, 1)))
