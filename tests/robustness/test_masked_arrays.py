"""Masked arrays (issue 17): numpy's coercion drops the mask and hands on the values under it;
phaserkit refuses an array with masked values, naming the argument (the library and the command
line alike, through _validate), and takes one with nothing masked as its data."""

from __future__ import annotations

import numpy as np
import pytest

import phaserkit as pk
from phaserkit import design, identify, model, plants

FS = 100.0
T = np.arange(2000) / FS
U = np.sin(2 * np.pi * T)
Y = np.sin(2 * np.pi * T - 0.3)
MASKED = np.ma.masked_array(U, mask=np.arange(U.size) == 5)


@pytest.mark.parametrize("call,name", [
    (lambda u: pk.Preisach.uniform(-1.0, 1.0, n=8).process(u), "u"),
    (lambda u: pk.SosFilter(np.array([[1.0, 0, 0, 1, 0, 0]])).process(u), "x"),
    (lambda u: plants.sma().process(u), "u"),
    (lambda u: identify.first_harmonic(u, Y, FS, 1.0), "u"),
    (lambda u: model.fit(u, Y, FS), "u"),
])
def test_masked_values_are_refused_naming_the_argument(call, name) -> None:
    with pytest.raises(ValueError, match=rf"^{name}: a masked array with 1 masked values \(the first at index 5\); "
                                         r"masked values are not dropped or filled silently"):
        call(MASKED)


def test_masked_coefficients_and_tables_are_refused() -> None:
    sos = np.ma.masked_array([[1.0, 0, 0, 1, 0, 0]], mask=[[0, 0, 0, 0, 0, 1]])
    with pytest.raises(ValueError, match=r"^sos: a masked array with 1 masked values \(the first at index \(0, 5\)\)"):
        pk.SosFilter(sos)
    with pytest.raises(ValueError, match=r"^amplitudes: a masked array"):
        design.variable_phaser(np.ma.masked_array([0.5, 1.0], mask=[0, 1]), [30.0, 40.0], (0.1, 1.0))


def test_an_array_with_nothing_masked_is_its_data() -> None:
    plain = np.ma.masked_array(U)  # mask nomask: nothing is lost
    f = pk.SosFilter(np.array([[0.5, 0.5, 0, 1, 0, 0]]))
    np.testing.assert_array_equal(f.process(plain), pk.SosFilter(np.array([[0.5, 0.5, 0, 1, 0, 0]])).process(U))
