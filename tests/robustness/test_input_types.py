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


# Found by tests/robustness/fuzz_native.py: float() of a 400-digit int raises OverflowError, which
# escaped from every entry point; it is a number beyond the float range, refused like inf.
HUGE = 10**400


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_numbers_beyond_the_float_range_are_value_errors(name):
    p = MAKERS[name]()
    p.process(np.array([0.3, -0.2]))
    before = p.state()
    with pytest.raises(ValueError, match="^u: .*float range"):
        p.process_sample(HUGE)
    with pytest.raises(ValueError, match="^(u|x): .*float range"):
        p.process([0.1, HUGE])
    after = p.state()
    if name == "plant":
        np.testing.assert_array_equal(after.linear, before.linear)
        np.testing.assert_array_equal(after.hysteresis, before.hysteresis)
    else:
        np.testing.assert_array_equal(after, before)
    with pytest.raises(ValueError, match="^u_max: .*float range"):
        pk.Preisach.uniform(-1.0, HUGE, n=4)
    with pytest.raises(ValueError, match="^alpha: .*float range"):
        pk.Preisach.from_relays([HUGE], [0.0], [1.0])


def test_in_place_on_empty_blocks():
    # out=x is allowed at every length; for empty blocks numpy reports no shared memory while the
    # native borrow check sees the same buffer (this was refused as "already borrowed")
    for f in (MAKERS["sos"](), pk.Plant(10.0, linear=1.0), pk.PDPhaser(10.0, 1.0, 100.0)):
        x = np.empty(0)
        assert f.process(x, out=x).shape == (0,)
        b = np.zeros(4)
        assert f.process(b[:0], out=b[1:1]).shape == (0,)


def test_corrupted_preisach_pickles_are_value_errors():
    import pickle

    from phaserkit import preisach

    p = pk.Preisach.gaussian(-1.0, 1.0, n=6)
    fn, (spec, extra, state) = p.__reduce__()
    assert pickle.loads(pickle.dumps(p)).output == p.output
    bad = [
        ({k: v for k, v in spec.items() if k != "kind"}, extra),
        ({**spec, "kind": "relayz"}, extra),
        (spec, {k: v for k, v in extra.items() if k != "initial_memory"}),
        (spec, {**extra, "capacity": -5}),
        (spec, {**extra, "capacity": 2**70}),
        (spec, {**extra, "chatter_tol": "x"}),
        ("spec", extra),
    ]
    for s, e in bad:
        with pytest.raises((ValueError, TypeError), match="state|capacity|chatter_tol"):
            preisach._rebuild(s, e, state)
