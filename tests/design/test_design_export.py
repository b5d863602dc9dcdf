"""Design files and code (design.to_json, from_json, save, load, c_header).

Oracles: equality of the designs read back, and the system C compiler running the header
against scipy.signal.sosfilt, the stream and a direct-form-I loop written out here.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
from scipy import signal

from phaserkit import design as D

from _tolerance import assert_close_to_peak  # noqa: E402

SMA = dict(phi_deg=38.0, band_hz=(0.01, 0.1))  # paper eq. (23)


# ---------------------------------------------------------------------------------------------
# the variable design of test_design_variable.py (written out there too)

AMPS = [1.0, 3.0, 7.0]
PHIS = [1.5, 3.0, 4.0]
PIEZO_BAND = (0.05, 5.0)


@pytest.fixture(scope="module")
def vdesign():
    return D.variable_phaser(AMPS, PHIS, PIEZO_BAND, order=4)


# ---------------------------------------------------------------------------------------------
# JSON


def test_json_round_trip_is_identical(tmp_path):
    for ph in (D.lead_phaser(**SMA), D.lead_phaser(-3.0, (0.05, 5.0), order=3, method="matsuda"), D.paper_phaser(24)):
        path = tmp_path / "d.json"
        D.save(ph, path)
        back = D.load(path)
        assert back == ph
        assert np.array_equal(back.sos(50.0), ph.sos(50.0))
    text = D.to_json(D.lead_phaser(**SMA)).replace('"version": 1', '"version": 99')
    with pytest.raises(ValueError, match="version"):
        D.from_json(text)
    with pytest.raises(ValueError, match="format"):
        D.from_json('{"kind": "lead"}')


def test_json_round_trips_every_kind(tmp_path, vdesign):
    for d in (vdesign, D.hilbert_phaser(20.0, 41, window="blackman"), D.hilbert_phaser(5.0, 21, window=("kaiser", 5.0)), D.pd_phaser(15.0, 3.0, rolloff_hz=40.0), D.paper_phaser(23)):
        p = tmp_path / "x.json"
        D.save(d, p)
        assert D.load(p) == d
    with pytest.raises(TypeError, match="design"):
        D.to_json(object())


# ---------------------------------------------------------------------------------------------
# C header, compiled by the system compiler

GCC = shutil.which("gcc") or shutil.which("cc")
needs_cc = pytest.mark.skipif(GCC is None, reason="no system C compiler (gcc/cc) on PATH")
FIXED_MAIN = r"""
#include <stdio.h>
#include "phaser_gen.h"
int main(void) {
    gen_state s; double x;
    gen_reset(&s);
    while (scanf("%lf", &x) == 1) printf("%.17g\n", gen_step(&s, x));
    return 0;
}
"""
VARIABLE_MAIN = r"""
#include <stdio.h>
#include "phaser_gen.h"
int main(void) {
    gen_state s; double a, x;
    gen_reset(&s);
    while (scanf("%lf %lf", &a, &x) == 2) printf("%.17g\n", gen_step_at(&s, a, x));
    return 0;
}
"""


def compile_and_run(tmp_path, header, main, stdin):
    (tmp_path / "phaser_gen.h").write_text(header)
    (tmp_path / "main.c").write_text(main)
    exe = tmp_path / "prog"
    subprocess.run([GCC, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-o", str(exe), str(tmp_path / "main.c")],
                   check=True, capture_output=True, text=True)
    out = subprocess.run([str(exe)], input=stdin, check=True, capture_output=True, text=True).stdout
    return np.array([float(v) for v in out.split()])


@needs_cc
def test_c_header_fixed_matches_python(tmp_path):
    ph = D.lead_phaser(38.0, (0.01, 0.1), order=5)
    fs = 20.0
    x = np.random.default_rng(7).standard_normal(3000)
    y_c = compile_and_run(tmp_path, D.c_header(ph, fs, name="gen"), FIXED_MAIN, "\n".join(repr(float(v)) for v in x))
    y_ref = signal.sosfilt(ph.sos(fs), x)
    # The C step, sosfilt and the Rust stream round in different orders (gcc contracts a*b+c into
    # FMA on aarch64, not on x86-64). The poles sit ~3e-3 inside the unit circle (0.01 Hz at 20 Hz),
    # so each section's rounding error is amplified by ~1/(1-|p|) ~ 300 over five sections: 1e-10
    # of the output's peak (~4.5e5 eps) holds on any IEEE double machine; a wrong coefficient
    # or a state update in the wrong order is off by more than 1e-3 of the peak.
    assert_close_to_peak(y_c, y_ref, 1e-10, what="C header vs sosfilt:")
    try:
        from phaserkit import filters  # noqa: F401
    except ImportError:
        return  # the stream is checked against sosfilt in test_design.py once filters lands
    assert_close_to_peak(y_c, ph.stream(fs).process(x), 1e-10, what="C header vs stream:")


@needs_cc
def test_c_header_variable_matches_reference(tmp_path, vdesign):
    fs = 200.0
    rng = np.random.default_rng(11)
    n = 2000
    x = rng.standard_normal(n)
    amp = np.clip(np.cumsum(rng.normal(0, 0.2, n)) + 4.0, 0.0, 9.0)  # wanders past both table ends
    stdin = "\n".join(f"{float(a)!r} {float(v)!r}" for a, v in zip(amp, x))
    y_c = compile_and_run(tmp_path, D.c_header(vdesign, fs, name="gen"), VARIABLE_MAIN, stdin)
    # reference: per-sample linear interpolation of every coefficient, direct form I, written out
    tab = vdesign.sos_table(fs)
    ns = tab.shape[1]
    st = np.zeros((ns, 4))
    y_ref = np.empty(n)
    for t in range(n):
        c = np.array([[np.interp(amp[t], AMPS, tab[:, i, k]) for k in range(6)] for i in range(ns)])
        v = x[t]
        for i in range(ns):
            b0, b1, b2, a0, a1, a2 = c[i]
            out = (b0 * v + b1 * st[i, 0] + b2 * st[i, 1] - a1 * st[i, 2] - a2 * st[i, 3]) / a0
            st[i] = [v, st[i, 0], out, st[i, 2]]
            v = out
        y_ref[t] = v
    # different rounding order in C (FMA contraction on aarch64) and in numpy: 1e-10 of the peak
    # (see test_c_header_fixed_matches_python); interpolating the wrong coefficient is off by >1e-3
    assert_close_to_peak(y_c, y_ref, 1e-10, what="C header vs reference:")
    try:
        from phaserkit import filters
    except ImportError:
        return
    # the streaming filter, amplitude = |x| (instantaneous estimator), gives the same samples
    x2 = 4.0 * x
    y_c2 = compile_and_run(tmp_path, D.c_header(vdesign, fs, name="gen"), VARIABLE_MAIN,
                           "\n".join(f"{abs(float(v))!r} {float(v)!r}" for v in x2))
    s = filters.VariablePhaser(vdesign.amplitudes, tab, estimator="instantaneous", interp="linear")
    y_s = s.process(x2)
    assert_close_to_peak(y_c2, y_s, 1e-10, what="C header vs stream:")


def test_c_header_bad_name():
    with pytest.raises(ValueError, match="name"):
        D.c_header(D.lead_phaser(10.0, (1.0, 10.0)), 100.0, name="my phaser")
    with pytest.raises(ValueError, match=r"fs.*Nyquist"):
        D.c_header(D.lead_phaser(10.0, (1.0, 10.0)), 15.0)


# ---------------------------------------------------------------------------------------------
# bad inputs: ValueError / TypeError naming the argument (review findings)


def _json_without(obj, key):
    import json

    d = json.loads(D.to_json(obj))
    del d[key]
    return json.dumps(d)


@pytest.mark.parametrize("obj, key", [
    (lambda: D.lead_phaser(30.0, (1.0, 10.0), order=2), "phi_deg"),
    (lambda: D.lead_phaser(30.0, (1.0, 10.0), order=2), "zeros"),
    (lambda: D.lead_phaser(30.0, (1.0, 10.0), order=2), "gain"),
    (lambda: D.lead_phaser(30.0, (1.0, 10.0), order=2), "method"),
    (lambda: D.variable_phaser([1.0, 3.0], [1.5, 3.0], (0.05, 5.0), order=2), "designs"),
    (lambda: D.variable_phaser([1.0, 3.0], [1.5, 3.0], (0.05, 5.0), order=2), "band_hz"),
    (lambda: D.hilbert_phaser(30.0, 31), "numtaps"),
    (lambda: D.pd_phaser(30.0, 1.0), "f0_hz"),
])
def test_from_json_missing_key_names_it(obj, key):
    with pytest.raises(ValueError, match=rf"text\.{key}: missing"):
        D.from_json(_json_without(obj(), key))


def test_from_json_ill_typed_fields():
    import json

    d = json.loads(D.to_json(D.lead_phaser(30.0, (1.0, 10.0), order=2)))
    with pytest.raises(ValueError, match=r"text\.zeros: expected a list of \[real, imag\] pairs"):
        D.from_json(json.dumps({**d, "zeros": [[1, 2], [3]]}))
    with pytest.raises(TypeError, match=r"text\.gain"):
        D.from_json(json.dumps({**d, "gain": None}))
    v = json.loads(D.to_json(D.variable_phaser([1.0, 3.0], [1.5, 3.0], (0.05, 5.0), order=2)))
    with pytest.raises(ValueError, match=r"text\.designs: expected a list of 2 designs"):
        D.from_json(json.dumps({**v, "designs": v["designs"][:1]}))
    broken = {**v, "designs": [dict(v["designs"][0]), v["designs"][1]]}
    del broken["designs"][0]["poles"]
    with pytest.raises(ValueError, match=r"text\.designs\[0\]\.poles: missing"):
        D.from_json(json.dumps(broken))
    with pytest.raises(TypeError, match="text"):
        D.from_json(None)
