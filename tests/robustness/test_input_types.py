"""Inputs numpy would cast silently (complex: imaginary part dropped; text: parsed) are refused
with a TypeError naming the argument, and the state is left as it was."""

import numpy as np
import pytest
from scipy import signal

import phaserkit as pk

MAKERS = {
    "preisach": lambda: pk.Preisach.gaussian(-1.0, 1.0, n=10),
    "sos": lambda: pk.SosFilter(signal.butter(2, 0.1, output="sos")),
    "plant": lambda: pk.plants.piezo(),
}


@pytest.mark.parametrize("name", sorted(MAKERS))
@pytest.mark.parametrize("bad", [np.array([0.1 + 0.2j, 0.3]), [0.1, 1j], np.array(["0.1", "0.2"]), ["0.1"]])
def test_complex_and_text_blocks_are_refused(name, bad):
    p, q = MAKERS[name](), MAKERS[name]()
    u = np.array([0.3, -0.2, 0.1])
    p.process(u)
    q.process(u)
    with pytest.raises(TypeError, match="u|x"):
        p.process(bad)
    np.testing.assert_array_equal(p.process(u), q.process(u))


@pytest.mark.parametrize("bad", ["0.5", [0.5], None, 1j, {}])
def test_filter_sample_and_state_name_the_argument(bad):
    f = MAKERS["sos"]()
    with pytest.raises(TypeError, match="^u: "):
        f.process_sample(bad)
    # a state of the wrong kind or shape: an error naming `state`, the state kept
    before = f.state()
    with pytest.raises((TypeError, ValueError), match="^state"):
        f.set_state(bad if not isinstance(bad, complex) else np.array([bad] * 2))
    np.testing.assert_array_equal(f.state(), before)
