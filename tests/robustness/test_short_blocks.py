"""The short-block path of every streaming processor (slices taken without numpy's borrow
registry) must give what the general path gives, and hand every case it cannot take safely
(an `out` overlapping the input, unaligned or read-only buffers) to the general path."""

import numpy as np
import pytest
from scipy import signal

import phaserkit as pk


def makers():
    sos = signal.butter(4, 0.05, output="sos")
    return {
        "preisach": lambda: pk.Preisach.gaussian(-1.0, 1.0, n=12),
        "sos": lambda: pk.SosFilter(sos),
        "plant": lambda: pk.plants.piezo(),
    }


MAKERS = makers()


def unaligned(values):
    """A float64 array whose data starts one byte into its buffer (numpy flags it unaligned)."""
    buf = bytearray(8 * len(values) + 1)
    a = np.ndarray(shape=(len(values),), dtype=np.float64, buffer=buf, offset=1)
    a[:] = values
    assert not a.flags.aligned
    return a


@pytest.mark.parametrize("name", sorted(MAKERS))
@pytest.mark.parametrize("n", [1, 2, 7, 300, 3000])
def test_overlapping_out_views(name, n):
    make = MAKERS[name]
    base = np.random.default_rng(n).uniform(-1, 1, n + 1)
    for u_sl, o_sl in ((slice(0, n), slice(1, n + 1)), (slice(1, n + 1), slice(0, n))):
        a = base.copy()
        expect = make().process(a[u_sl].copy())
        r = make().process(a[u_sl], out=a[o_sl])
        np.testing.assert_array_equal(r, expect)
        np.testing.assert_array_equal(a[o_sl], expect)


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_unaligned_buffers_and_chunks(name):
    make = MAKERS[name]
    u = np.random.default_rng(3).uniform(-1, 1, 50)
    expect = make().process(u.copy())
    p = make()
    got = np.concatenate([p.process(unaligned(u[i : i + 5])) for i in range(0, 50, 5)])
    np.testing.assert_array_equal(got, expect)
    # long unaligned inputs take the general path (copied by the Python layer)
    v = np.random.default_rng(4).uniform(-1, 1, 3000)
    np.testing.assert_array_equal(make().process(unaligned(v)), make().process(v.copy()))
    # an unaligned `out` cannot be written in place: refused, naming it, the state kept
    q, r = make(), make()
    q.process(u[:5])
    r.process(u[:5])
    for n in (5, 3000):
        with pytest.raises(TypeError, match="out"):
            q.process(np.zeros(n), out=unaligned(np.zeros(n)))
    np.testing.assert_array_equal(q.process(u), r.process(u))


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_bad_short_blocks_leave_state(name):
    make = MAKERS[name]
    p, q = make(), make()
    u = np.array([0.3, -0.2])
    p.process(u)
    q.process(u)
    with pytest.raises(ValueError, match="1"):
        p.process(np.array([0.1, np.nan]))
    ro = np.zeros(2)
    ro.flags.writeable = False
    with pytest.raises(ValueError):
        p.process(np.array([0.5, 0.4]), out=ro)
    with pytest.raises(ValueError):
        p.process(np.array([0.5, 0.4]), out=np.zeros(3))
    np.testing.assert_array_equal(p.process(np.array([0.5, -0.4])), q.process(np.array([0.5, -0.4])))
