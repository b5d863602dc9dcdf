"""Loop measures against shapes whose lengths and distances are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from phaserkit import measures


def ellipse(a: float, b: float, phi: float, n: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    """u = -a cos t, y = -b cos(t - phi), t in [0, 2 pi]: one loop from the input minimum."""
    t = np.linspace(0.0, 2.0 * math.pi, n)
    return -a * np.cos(t), -b * np.cos(t - phi)


def slow_perimeter(u: np.ndarray, y: np.ndarray) -> float:
    total = 0.0
    for i in range(len(u) - 1):
        total += math.sqrt((u[i + 1] - u[i]) ** 2 + (y[i + 1] - y[i]) ** 2)
    return total


# --- M_l -------------------------------------------------------------------------------------


def test_length_of_circle_polygon_is_exact() -> None:
    # N equal chords of a circle of radius R: 2 N R sin(pi / N)
    n, r = 50, 2.5
    t = np.linspace(0, 2 * math.pi, n + 1)
    got = measures.loop_length(r * np.cos(t), r * np.sin(t))
    assert got == pytest.approx(2 * n * r * math.sin(math.pi / n), rel=1e-12)


def test_length_of_ellipse_matches_ramanujan() -> None:
    # a phase-shifted sine pair traces an ellipse with semi-axes from the 2x2 form
    a, b, phi = 3.0, 1.0, 0.0
    t = np.linspace(0, 2 * math.pi, 200001)
    u, y = a * np.cos(t), b * np.sin(t)
    h = ((a - b) / (a + b)) ** 2
    ramanujan = math.pi * (a + b) * (1 + 3 * h / (10 + math.sqrt(4 - 3 * h)))
    assert measures.loop_length(u, y) == pytest.approx(ramanujan, rel=1e-6)
    del phi


def test_length_of_collapsed_loop_is_twice_the_segment() -> None:
    u, _ = ellipse(2.0, 1.0, 0.0)
    y = 0.75 * u
    assert measures.loop_length(u, y) == pytest.approx(2 * math.hypot(4.0, 3.0), rel=1e-6)


def test_length_matches_slow_sum_on_random_polyline() -> None:
    rng = np.random.default_rng(3)
    u, y = rng.standard_normal(300), rng.standard_normal(300)
    assert measures.loop_length(u, y) == pytest.approx(slow_perimeter(u, y), rel=1e-12)


def test_length_filter_removes_noise_overestimate() -> None:
    from scipy.signal import butter

    u, y = ellipse(1.0, 1.0, 0.5, n=20001)
    rng = np.random.default_rng(1)
    noisy_u = u + 0.01 * rng.standard_normal(u.size)
    noisy_y = y + 0.01 * rng.standard_normal(u.size)
    clean = measures.loop_length(u, y)
    raw = measures.loop_length(noisy_u, noisy_y)
    sos = butter(2, 0.005, output="sos")
    filtered = measures.loop_length(noisy_u, noisy_y, filter=sos, discard=2000)
    assert raw > 3 * clean  # noise inflates the polyline a lot
    # after filtering (and dropping the start-up), close to the clean arc of the kept samples
    ref = measures.loop_length(u[2000:], y[2000:])
    assert filtered == pytest.approx(ref, rel=0.05)


def test_length_filter_forms_agree() -> None:
    from scipy.signal import butter, sosfilt

    u, y = ellipse(1.0, 0.5, 0.4, n=2001)
    sos = butter(2, 0.05, output="sos")
    a = measures.loop_length(u, y, filter=sos)
    b = measures.loop_length(u, y, filter=lambda x: sosfilt(sos, x))
    assert a == pytest.approx(b, rel=1e-12)


# --- M_a -------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [4, 10, 100])
@pytest.mark.parametrize("phi", [0.1, 0.6, 1.2])
def test_distance_of_ellipse_closed_form(n: int, phi: float) -> None:
    # ascending point at t = i pi / n, descending at 2 pi - i pi / n: same u, y apart by
    # 2 b sin(phi) sin(i pi / n); the sum over i = 0..n is 2 b sin(phi) cot(pi / (2 n))
    b = 1.7
    u, y = ellipse(2.0, b, phi, n=2 * 3000 + 1)
    expected = sum(2 * b * math.sin(phi) * math.sin(i * math.pi / n) for i in range(n + 1))
    assert measures.loop_distance(u, y, n) == pytest.approx(expected, rel=1e-5)
    assert measures.loop_distance(u, y, n, mean=True) == pytest.approx(expected / (n + 1), rel=1e-5)


def no_loop(u, y, shift: float = 0.0) -> float:
    """Bound on M_a for a loop without hysteresis (was abs=1e-9, tied to nothing).

    M_a (n = 100) sums 101 distances between points of the two paths; on one curve each is the
    rounding of the interpolated points, a few eps of the loop's size (its largest |u| or |y|,
    plus any offset added to both). 1e-12 x 101 x size: measured <= 3e-16 x 101 x size here, and a
    loop with any lag (an ellipse with 0.05 rad) has M_a > 1e-2 of its size.
    """
    return 1e-12 * 101 * (max(float(np.max(np.abs(u))), float(np.max(np.abs(y)))) + abs(shift))


def test_distance_of_straight_line_is_zero() -> None:
    u, _ = ellipse(1.0, 1.0, 0.0)
    assert measures.loop_distance(u, 3.0 * u - 1.0) <= no_loop(u, 3.0 * u - 1.0)
    # a triangle wave through a static nonlinearity: still one curve, no hysteresis
    tri = np.concatenate([np.linspace(-1, 1, 501), np.linspace(1, -1, 501)[1:]])
    assert measures.loop_distance(tri, np.tanh(3 * tri)) <= no_loop(tri, np.tanh(3 * tri))


def test_distance_of_clipped_loop_without_hysteresis_is_zero() -> None:
    # a clipped sine holds its maximum for a while: the split goes through the plateau's middle
    t = np.linspace(0.0, 2.0 * math.pi, 4001)
    u = np.clip(-1.5 * np.cos(t), -1.0, 1.0)
    assert measures.loop_distance(u, np.tanh(2 * u)) <= no_loop(u, np.tanh(2 * u))


def test_distance_starting_at_maximum_is_mirror() -> None:
    u, y = ellipse(1.0, 1.0, 0.4)
    # the same distances in mirrored order: relative, rounding of the sum (a wrong split is > 1e-2 off)
    assert measures.loop_distance(-u, -y) == pytest.approx(measures.loop_distance(u, y), rel=1e-9)


def test_distance_input_pairing_ignores_asymmetric_speed() -> None:
    up = np.linspace(-1, 1, 301)
    down = np.cos(np.linspace(0, np.pi, 901))[1:]  # slower, and sine-shaped, on the way down
    u = np.concatenate([up, down])
    y = u**3
    # abs 1e-3 on a loop of size 1: interpolation of a cubic between samples (physical, not rounding);
    # time pairing gives > 1
    assert measures.loop_distance(u, y, pairing="input") == pytest.approx(0.0, abs=1e-3)
    assert measures.loop_distance(u, y, pairing="time") > 1.0  # eq. 21 pairs by time


def test_distance_grows_with_lag() -> None:
    vals = [measures.loop_distance(*ellipse(1.0, 1.0, p)) for p in (0.05, 0.2, 0.5)]
    assert vals[0] < vals[1] < vals[2]


@settings(max_examples=30, deadline=None)
@given(
    a=st.floats(0.1, 10.0),
    b=st.floats(0.1, 10.0),
    phi=st.floats(0.0, 1.5),
    shift=st.floats(-5.0, 5.0),
)
def test_distance_invariant_to_offset_and_proportional_to_scale(a: float, b: float, phi: float, shift: float) -> None:
    u, y = ellipse(a, b, phi, n=1001)
    base = measures.loop_distance(u, y)
    # relative 1e-9 for a real loop; for phi ~ 0 base is itself rounding, bounded by no_loop (the
    # shift enters the points' size); measured <= 2.4e-16 x 101 x size
    assert measures.loop_distance(u + shift, y - shift) == pytest.approx(base, rel=1e-9, abs=no_loop(u, y, shift))
    assert measures.loop_distance(2 * u, 2 * y) == pytest.approx(2 * base, rel=1e-9, abs=no_loop(2 * u, 2 * y))


def test_measures_reject_bad_input() -> None:
    with pytest.raises(ValueError, match="same length"):
        measures.loop_length([0, 1, 2], [0, 1])
    with pytest.raises(ValueError, match=r"u\[1\]"):
        measures.loop_length([0, np.nan, 2], [0, 1, 2])
    with pytest.raises(ValueError, match="constant"):
        measures.loop_distance([1, 1, 1, 1], [0, 1, 2, 3])
    with pytest.raises(ValueError, match="n: must be >= 1"):
        measures.loop_distance(*ellipse(1, 1, 0.1), n=0)
    with pytest.raises(ValueError, match="first or last"):
        measures.loop_distance(np.linspace(0, 1, 10), np.zeros(10))
    with pytest.raises(ValueError, match="pairing"):
        measures.loop_distance(*ellipse(1, 1, 0.1), pairing="space")
    with pytest.raises(TypeError):
        measures.loop_length("abc", [1, 2, 3])


# --- loops -----------------------------------------------------------------------------------


def test_loops_cut_clean_sine_at_minima() -> None:
    fs, f = 1000.0, 2.0
    t = np.arange(0, 5.2, 1 / fs)
    u = np.sin(2 * np.pi * f * t)
    got = measures.loops(u, u**2)
    minima = [int(round((0.75 + k) / f * fs)) for k in range(11) if (0.75 + k) / f < 5.2]
    assert len(got) == len(minima) - 1
    for lp, m0, m1 in zip(got, minima, minima[1:]):
        assert abs(lp.start - m0) <= 1 and abs(lp.stop - m1) <= 1
        assert lp.amplitude == pytest.approx(1.0, abs=1e-4)
        assert lp.u[0] == pytest.approx(-1.0, abs=1e-4)


def test_loops_robust_to_noise_plateaus_and_glitches() -> None:
    rng = np.random.default_rng(7)
    fs = 500.0
    t = np.arange(0, 8.0, 1 / fs)
    # trapezoid-like: clipped sine (plateaus), plus noise, plus single-sample glitches
    u = np.clip(1.5 * np.sin(2 * np.pi * 0.5 * t), -1, 1) + 0.02 * rng.standard_normal(t.size)
    for i in rng.integers(100, t.size - 100, 12):
        u[i] += rng.choice([-3.0, 3.0])
    got = measures.loops(u, u)
    assert len(got) == 3  # minima at 1.5, 3.5, 5.5, 7.5 s
    for lp, m0 in zip(got, (1.5, 3.5, 5.5)):
        assert abs(lp.start / fs - m0) < 0.05  # the middle of the bottom plateau
        assert abs(lp.turn / fs - (m0 + 1.0)) < 0.05


def test_loops_min_excursion_controls_what_counts() -> None:
    t = np.arange(0, 4.0, 0.001)
    # big 1 Hz swing with a 0.15 ripple at 9 Hz: ripples are reversals only below the threshold
    u = np.sin(2 * np.pi * t) + 0.15 * np.sin(2 * np.pi * 9 * t)
    big = measures.loops(u, u, min_excursion=0.8)
    small = measures.loops(u, u, min_excursion=0.05)
    assert len(big) == 3
    assert len(small) > 3 * len(big)
    with pytest.raises(ValueError, match="min_excursion"):
        measures.loops(u, u, min_excursion=-1.0)


def test_loops_of_constant_input_is_empty() -> None:
    assert measures.loops(np.zeros(100), np.zeros(100)) == []


def test_loops_start_max() -> None:
    t = np.arange(0, 3.3, 0.001)
    u = np.sin(2 * np.pi * t)
    for lp in measures.loops(u, u, start="max"):
        assert lp.u[0] == pytest.approx(1.0, abs=1e-4) and lp.u[-1] == pytest.approx(1.0, abs=1e-4)


def test_loops_on_real_piezo_recording(shared_data) -> None:
    d = np.load(shared_data / "piezo_tue_150V_1Hz" / "piezo_150V_1Hz.npz")
    u, y = d["u_V"].astype(float), d["y_um"].astype(float)
    fs = 1.0 / float(np.median(np.diff(d["t_s"])))
    got = measures.loops(u, y)
    # a 1 Hz sine during 6.7 s: six complete min-to-min loops, one period each
    assert len(got) == 6
    periods = np.array([(lp.stop - lp.start) / fs for lp in got[1:]])
    assert np.all(np.abs(periods - 1.0) < 0.002)
    # the noisy displacement (0.05 um rms) cut as the "input" gives the same number of loops,
    # shifted by the lag (7.45 deg at 1 Hz ~ 21 ms)
    back = measures.loops(y, u)
    assert len(back) == len(got)
    shifts = np.array([(b.start - a.start) / fs for a, b in zip(got[1:], back[1:])])
    assert np.all(np.abs(shifts - 7.45 / 360.0) < 0.01)
    # steady loops have a stable, nonzero M_a
    ma = np.array([lp.distance(mean=True) for lp in got[1:]])
    assert ma.min() > 0 and ma.max() / ma.min() < 1.05


def test_loops_on_real_bh_cycles(shared_data) -> None:
    d = np.load(shared_data / "bh_nist_1021steel" / "bh_1021_annealed.npz")
    per = int(d["samples_per_cycle"])
    starts = []
    for row in (0, 9, 15, 33):  # 17 A/m (noisy, 1.5 % of the swing) up to saturation
        h, b = np.tile(d["H_Apm"][row], 3), np.tile(d["B_T"][row], 3)
        got = measures.loops(h.astype(float), b.astype(float))
        # three steady periods hold two complete min-to-min loops of one period each
        assert len(got) == 2
        for lp in got:
            assert abs((lp.stop - lp.start) - per) <= 3
            assert abs((lp.turn - lp.start) - per / 2) <= 0.02 * per
        starts.append(got[0].start)
    # every level is driven with the same phase: the cuts agree across amplitudes
    assert np.ptp(starts) <= 0.02 * per


# --- P_C -------------------------------------------------------------------------------------


def test_performance_is_worst_over_grid() -> None:
    grid = np.array([[0.1, 0.7, 0.2], [0.4, np.nan, 0.3]])
    assert measures.performance(grid) == 0.7
    amps, freqs = [1.0, 2.0, 3.0], [0.1, 0.5]
    calls = []

    def m(a: float, f: float) -> float:
        calls.append((a, f))
        return a / (1 + f)

    assert measures.performance(m, amplitudes=amps, freqs_hz=freqs) == pytest.approx(3.0 / 1.1)
    assert sorted(calls) == sorted((a, f) for a in amps for f in freqs)


def test_performance_errors() -> None:
    with pytest.raises(ValueError, match="required"):
        measures.performance(lambda a, f: 0.0)
    with pytest.raises(ValueError, match="NaN"):
        measures.performance([np.nan, np.nan])
    with pytest.raises(ValueError, match="no values"):
        measures.performance([])


@pytest.mark.parametrize("n_samples", [10, 37, 400, 401, 1000])
def test_line_has_zero_distance_whatever_the_sampling(n_samples):
    """The turn between two samples (an even count around a sine's peak) must not fake hysteresis."""
    t = np.linspace(0.0, 2.0 * np.pi, n_samples)
    for u in (-np.cos(t), np.cos(t)):
        assert measures.loop_distance(u, 2.0 * u + 1.0) <= no_loop(u, 2.0 * u + 1.0)
    # and a lagging ellipse keeps its distance, independent of the sample count
    dense = measures.loop_distance(-np.cos(np.linspace(0, 2 * np.pi, 20001)), -np.cos(np.linspace(0, 2 * np.pi, 20001) - 0.3), mean=True)
    if n_samples >= 400:
        assert measures.loop_distance(-np.cos(t), -np.cos(t - 0.3), mean=True) == pytest.approx(dense, rel=2e-3)


def test_bad_arguments_name_themselves() -> None:
    t = np.linspace(0, 2 * np.pi, 201)
    u, y = -np.cos(t), -np.cos(t - 0.3)
    for n in (10**9, 2**70):
        with pytest.raises(ValueError, match="n: must lie in"):
            measures.loop_distance(u, y, n)  # was MemoryError / a multi-GB allocation
    with pytest.raises(TypeError, match="filter"):
        measures.loop_length(u, y, filter="abc")
    with pytest.raises(ValueError, match="filter"):
        measures.loop_length(u, y, filter=np.full((1, 6), np.nan))
    with pytest.raises(ValueError, match="filter"):
        measures.loop_length(u, y, filter=np.array([[1.0, 0, 0, 2.0, 0, 0]]))
    for bad in (None, "abc", [1j], [[1.0], [1.0, 2.0]]):
        with pytest.raises(TypeError, match="measure"):
            measures.performance(bad)
    with pytest.raises(TypeError, match="measure"):
        measures.performance(lambda a, f: None, amplitudes=[1.0], freqs_hz=[1.0])


# --- the reversal finder's blocks against the sample-by-sample form ---------------------------


def _signals(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    t = np.linspace(0, rng.uniform(1, 12), n)
    out = [
        rng.standard_normal(n),                                          # a reversal nearly every sample
        np.sin(2 * np.pi * t) + 0.05 * rng.standard_normal(n),
        np.round(3 * np.sin(2 * np.pi * t * rng.uniform(0.5, 3)), 1),    # quantised: plateaus, exact ties
        np.clip(1.5 * np.sin(2 * np.pi * t), -1, 1),                     # clipped: long plateaus
        np.cumsum(rng.standard_normal(n)),                               # random walk
        np.where(t < t[n // 3], 0.0, np.sin(2 * np.pi * t + rng.uniform(0, 6))),  # rest, then a sine
        np.repeat(rng.integers(-3, 4, max(1, n // 50)).astype(float), 50)[:n],    # steps
    ]
    return [x for x in out if x.shape[0] == n]


def test_reversals_in_blocks_equal_the_sample_by_sample_form() -> None:
    from reference import reversals_by_sample

    rng = np.random.default_rng(2027)
    checked = 0
    for n in (3, 10, 255, 256, 257, 1000, 5000, 70000):
        for x in _signals(rng, n):
            span = float(np.ptp(x))
            for thr in (1e-3 * span or 1.0, 0.1 * span or 1.0, 0.5 * span or 1.0, 2.0 * span or 1.0):
                assert measures._reversals(x, thr) == reversals_by_sample(x, thr), (n, thr)
                checked += 1
    assert checked > 150
