"""Field world physics, piece by piece: water, optics, front end, BER, bits, geometry, fading."""

import math

import numpy as np
import pytest
from scipy import stats

from uwoc_ros.core.world import fading, geometry, optics, photodiode, water
from uwoc_ros.core.world.photodiode import FrontEndConfig

FRONT_END = FrontEndConfig(model='photodiode', responsivity_a_per_w=0.3,
                           transimpedance_ohm=1e5, post_gain=500.0, bandwidth_hz=1e6,
                           dark_current_a=1e-9, amplifier_noise_a_per_sqrt_hz=1e-12,
                           temperature_k=288.15, adc_bits=16, adc_full_scale_v=3.3,
                           vd_window_s=0.1)
# z of a two-sided test with false-alarm rate 1e-5 per check (the draws are seeded, so a
# failure is reproducible; with a fresh seed a correct implementation fails 1 in 1e5).
Z_1E5 = float(stats.norm.isf(0.5e-5))


def test_water_tables_as_published():
    published_c = {'pure_sea': 0.043, 'clear_ocean': 0.151, 'coastal_ocean': 0.398,
                   'turbid_harbor': 2.190, 'gabriel_pure_sea': 0.056,
                   'gabriel_clear_ocean': 0.149, 'gabriel_coastal': 0.304,
                   'gabriel_harbor': 2.17}
    assert set(water.WATER_TYPES) == set(published_c)
    for name, c in published_c.items():
        assert water.WATER_TYPES[name] == pytest.approx(c, abs=1e-12)
        assert water.attenuation_coefficient_per_m(name) == pytest.approx(c, abs=1e-12)
    assert water.WATER_TYPES['clear_ocean'] == 0.151  # the paper scenario's value, exactly
    assert water.attenuation_coefficient_per_m('custom', 0.2) == 0.2
    with pytest.raises(ValueError, match='unknown water type'):
        water.attenuation_coefficient_per_m('bathtub')
    with pytest.raises(ValueError, match='custom'):
        water.attenuation_coefficient_per_m('custom', None)


def test_patterns_and_conversions():
    # the paper's exp(-θ²/(2σ²)) is exp(-(θ/w)²) with w = √2 σ
    sigma = 0.35
    theta = np.linspace(0, 1, 11)
    w = optics.gaussian_width_from_std(sigma)
    np.testing.assert_allclose(optics.relative_pattern(theta, 'gaussian', w),
                               np.exp(-theta ** 2 / (2 * sigma ** 2)), rtol=1e-14)
    assert optics.lambertian_order(math.radians(60)) == pytest.approx(1.0)
    m = optics.lambertian_order(math.radians(10))
    assert optics.relative_pattern(math.radians(10), 'lambertian', 1.0, m) == pytest.approx(0.5)
    assert optics.relative_pattern(math.radians(31), 'cosine_fov', 1.0,
                                   fov_rad=math.radians(30)) == 0.0
    assert optics.led_total_power_w(1.0, 'lambertian', 1.0, 1.0) == pytest.approx(math.pi)
    small = 0.05
    assert optics.led_total_power_w(1.0, 'gaussian', small) == pytest.approx(
        math.pi * small ** 2, rel=2e-3)


def _q_by_hand(on_current, background):
    q, k = 1.602176634e-19, 1.380649e-23
    thermal = 4 * k * 288.15 / 1e5 + 1e-24
    s1 = math.sqrt((2 * q * (on_current + background + 1e-9) + thermal) * 1e6)
    s0 = math.sqrt((2 * q * (background + 1e-9) + thermal) * 1e6)
    return on_current / (s1 + s0)


def test_ber_against_closed_form():
    currents = np.geomspace(1e-10, 1e-6, 25)
    for background in (0.0, 1e-8, 1e-6):
        q = photodiode.q_factor(FRONT_END, currents, background)
        hand = np.array([_q_by_hand(i, background) for i in currents])
        np.testing.assert_allclose(q, hand, rtol=1e-12)
        ber = photodiode.ook_ber(q)
        np.testing.assert_allclose(ber, [0.5 * math.erfc(x / math.sqrt(2)) for x in hand],
                                   rtol=1e-10)
        for target in (1e-6, 3.8e-3, 1e-9):
            current = photodiode.on_current_for_ber(FRONT_END, target, background)
            assert photodiode.ook_ber(photodiode.q_factor(
                FRONT_END, current, background)) == pytest.approx(target, rel=1e-9)
    assert float(photodiode.snr_db(-stats.norm.ppf(3.8e-3))) == pytest.approx(8.53, abs=0.005)
    direct = FrontEndConfig('direct_voltage', 0.5, 6e4, 1.0, 1.0, 0.0, 0.0, 293.0, 0, 1.0, 0.5,
                            vd_noise_std_v=5.15e-4, bit_noise_std_v=0.01)
    assert float(photodiode.q_factor(direct, 1e-6)) == pytest.approx(0.06 / (2 * 0.01))


@pytest.mark.parametrize('background', [0.0, 1e-8, 1e-6])
def test_ber_table_matches_the_erfc_within_its_bound(background):
    """BerTable against ook_ber(q_factor(...)) on 200 000 currents off the grid nodes: relative
    error < 1e-6 up to the table's end (Q = 9.5), absolute < Q(9.5) beyond it."""
    direct = FrontEndConfig('direct_voltage', 0.5, 6e4, 1.0, 1.0, 0.0, 0.0, 293.0, 0, 1.0, 0.5,
                            vd_noise_std_v=5.15e-4, bit_noise_std_v=0.01)
    floor = 0.5 * math.erfc(photodiode.BER_TABLE_MAX_Q / math.sqrt(2.0))
    for front_end in (FRONT_END, direct):
        table = photodiode.BerTable(front_end, background)
        end_a = table.points * table.step_a
        currents = np.random.default_rng(3).uniform(-0.1 * end_a, 1.3 * end_a, (1000, 200))
        exact = photodiode.ook_ber(photodiode.q_factor(front_end, currents, background))
        got = np.column_stack([table.window_mean(currents[:, j:j + 1])
                               for j in range(currents.shape[1])])
        inside = photodiode.q_factor(front_end, currents, background) <= \
            photodiode.BER_TABLE_MAX_Q
        assert inside.mean() > 0.5 and (~inside).any()
        assert np.max(np.abs(got - exact)[inside] / exact[inside]) < 1e-6
        assert np.max(np.abs(got - exact)[~inside]) <= floor
        np.testing.assert_allclose(table.window_mean(currents), exact.mean(axis=1), rtol=1e-6)
        work, index = np.empty(currents.shape), np.empty(currents.shape, dtype=np.intp)
        np.testing.assert_array_equal(table.window_mean(currents, work, index),
                                      table.window_mean(currents))


def test_vd_window_mean_and_adc():
    on = np.array([1e-8, 2e-8])
    vd = photodiode.vd_signal_v(FRONT_END, on, 1e-8)
    np.testing.assert_allclose(vd, 5e7 * (on / 2 + 1e-8 + 1e-9))
    # mean over T of white noise of one-sided density N has variance N / (2T)
    std = photodiode.vd_noise_std_v(FRONT_END, on, 1e-8, 0.1)
    density = 2 * 1.602176634e-19 * (on / 2 + 1.1e-8) + FRONT_END.circuit_noise_a2_per_hz
    np.testing.assert_allclose(std, 5e7 * np.sqrt(density / 0.2), rtol=1e-12)
    volts, saturated = photodiode.adc(FRONT_END, np.array([-0.1, 1.0, 3.3, 5.0]))
    lsb = 3.3 / 2 ** 16
    assert volts[0] == 0 and abs(volts[1] - 1.0) <= lsb / 2 and volts[3] == (2 ** 16 - 1) * lsb
    assert saturated.tolist() == [True, False, True, True]


@pytest.mark.parametrize('p', [1e-6, 2e-4, 3.8e-4, 3.8e-3, 0.05, 0.5, 0.97])
def test_binomial_counts_match_the_binomial(p):
    """Mean and variance of the counts within the false-alarm-1e-5 bounds; goodness of fit
    against the exact pmf (χ², false-alarm 1e-5)."""
    n, draws = 100_000, 40_000
    rng = np.random.default_rng(7)
    counts = photodiode.binomial_from_uniform(rng.random(draws), n, np.full(draws, p))
    mean, var = n * p, n * p * (1 - p)
    assert abs(counts.mean() - mean) <= Z_1E5 * math.sqrt(var / draws)
    # sample variance: (K-1) s²/σ² ~ χ²(K-1)
    chi2 = (draws - 1) * counts.var(ddof=1) / var
    assert stats.chi2.ppf(0.5e-5, draws - 1) <= chi2 <= stats.chi2.isf(0.5e-5, draws - 1)
    # χ² goodness of fit on bins with >= 50 expected counts
    low, high = stats.binom.ppf([1e-4, 1 - 1e-4], n, p)
    edges = np.unique(np.concatenate(([-0.5], np.arange(low, high + 1) + 0.5, [n + 0.5])))
    expected = np.diff(stats.binom.cdf(edges - 0.5 + 1e-9, n, p)) * draws
    observed = np.histogram(counts, edges)[0]
    merged_e, merged_o, acc_e, acc_o = [], [], 0.0, 0
    for e, o in zip(expected, observed):
        acc_e, acc_o = acc_e + e, acc_o + o
        if acc_e >= 50:
            merged_e.append(acc_e)
            merged_o.append(acc_o)
            acc_e, acc_o = 0.0, 0
    if merged_e and acc_e:
        merged_e[-1] += acc_e
        merged_o[-1] += acc_o
    if len(merged_e) > 1:
        merged_e = np.array(merged_e)
        statistic = np.sum((np.array(merged_o) - merged_e) ** 2 / merged_e)
        assert statistic <= stats.chi2.isf(1e-5, len(merged_e) - 1)


def test_binomial_edges():
    u = np.array([0.3, 0.99, 0.5])
    assert photodiode.binomial_from_uniform(u, 1000, np.zeros(3)).tolist() == [0, 0, 0]
    assert photodiode.binomial_from_uniform(u, 1000, np.ones(3)).tolist() == [1000] * 3
    # monotone in p for a fixed uniform: a better BER never gives more errors
    p = np.geomspace(1e-7, 0.5, 200)
    counts = photodiode.binomial_from_uniform(np.full(200, 0.7), 100_000, p)
    assert np.all(np.diff(counts) >= 0)


def test_binomial_of_a_uniform_at_the_end_of_its_interval_is_a_count():
    """The world's uniforms are ndtr of float32 normals: beyond about 5.4σ they round to
    exactly 0 or 1 (≈ 1e-7 per draw; met once in a 1000-run uwoc_sweep task as a count of
    -2**63 bit errors, a measured BER of -1.5e8). Such a u must give a count in [0, n],
    monotone in u: 0 the smallest, 1 the largest."""
    n = 100_000
    for p in (0.5, 0.9, 0.2, 1e-6, 3e-4):
        u = np.array([0.0, 1e-12, 0.5, 1.0 - 1e-12, 1.0])
        counts = photodiode.binomial_from_uniform(u, n, np.full(5, p))
        assert np.all((counts >= 0) & (counts <= n)), (p, counts)
        assert np.all(np.diff(counts) >= 0), (p, counts)


def test_los_rate_of_known_relative_motion():
    # B passes A tangentially at v: LOS rate v/d about z
    rate = geometry.los_rate_rad_per_s([0, 0, 0], [5, 0, 0], [0, 0, 0], [0, 0.5, 0])
    np.testing.assert_allclose(rate, [0, 0, 0.1], atol=1e-15)
    # radial motion does not turn the LOS
    np.testing.assert_allclose(
        geometry.los_rate_rad_per_s([0, 0, 0], [3, 4, 0], [0, 0, 0], [0.3, 0.4, 0]), 0,
        atol=1e-15)
    # random motion: the norm of ω equals the turning rate of u from finite differences
    rng = np.random.default_rng(3)
    for _ in range(20):
        pa, pb, va, vb = rng.normal(size=(4, 3))
        h = 1e-6
        u0 = geometry.line_of_sight(pa, pb)[0]
        u1 = geometry.line_of_sight(pa + h * va, pb + h * vb)[0]
        omega = geometry.los_rate_rad_per_s(pa, pb, va, vb)
        np.testing.assert_allclose(np.cross(omega, u0), (u1 - u0) / h, atol=1e-5)


def test_frames_and_angles():
    rot = geometry.rotation_from_rpy([0.1, -0.2, 0.3])
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    yaw = geometry.rotation_from_rpy([0, 0, math.pi / 2])
    np.testing.assert_allclose(yaw @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    angles = np.array([[0.3, -0.2], [-2.0, 1.0]])
    np.testing.assert_allclose(geometry.azimuth_elevation(geometry.boresight_body(angles)),
                               angles, atol=1e-14)
    assert float(geometry.angle_between([1, 0, 0], [1, 1e-9, 0])) == pytest.approx(1e-9)
    vector = np.array([0.2, 0.5, -0.1])
    np.testing.assert_allclose(geometry.world_to_body(rot, vector), rot.T @ vector)
    step = geometry.rotation_from_rpy([0.0, 0.0, 0.01])
    np.testing.assert_allclose(geometry.rotation_vector(step), [0, 0, 0.01], atol=1e-14)
    with pytest.raises(ValueError, match='same position'):
        geometry.line_of_sight([1, 2, 3], [1, 2, 3])


def test_fading_statistics_from_a_long_draw():
    """σ_I² and τc recovered from a long AR(1) lognormal draw on the world's grid."""
    sigma_i2, tau_c, dt = 0.1, 0.01, 0.005
    sigma = fading.log_intensity_std(sigma_i2)
    rho = fading.ar1_coefficient(dt, tau_c)
    block = fading.Ar1Block(20, rho, sigma)
    rng = np.random.default_rng(11)
    runs, blocks = 200, 500
    state = sigma * rng.standard_normal(runs)
    chunks = []
    for _ in range(blocks):
        z = block(rng.standard_normal((runs, 20)), state)
        state = z[:, -1]
        chunks.append(z)
    x = np.concatenate(chunks, axis=1)                     # (runs, 10 000 points = 50 s)
    intensity = np.exp(x - sigma ** 2 / 2)
    assert intensity.mean() == pytest.approx(1.0, abs=0.01)
    assert intensity.var() / intensity.mean() ** 2 == pytest.approx(sigma_i2, rel=0.03)
    lag = 2  # τc / dt
    centred = x - x.mean()
    corr = np.mean(centred[:, lag:] * centred[:, :-lag]) / np.mean(centred ** 2)
    assert -lag * dt / math.log(corr) == pytest.approx(tau_c, rel=0.03)


@pytest.mark.parametrize('rho', [0.999, 0.9, 0.5, 0.01])
def test_ar1_block_equals_the_recursion(rho):
    block = fading.Ar1Block(80, rho, 0.3)
    rng = np.random.default_rng(1)
    xi, start = rng.standard_normal((5, 80)), rng.standard_normal(5)
    expected = np.empty((5, 80))
    previous = start
    for j in range(80):
        previous = rho * previous + 0.3 * math.sqrt(1 - rho * rho) * xi[:, j]
        expected[:, j] = previous
    np.testing.assert_allclose(block(xi, start), expected, rtol=0, atol=1e-12)


def test_fading_substeps_follow_the_coherence_time():
    on = fading.FadingConfig(True, 0.1, 0.01, 2.0, 0.0)
    assert fading.fading_substeps(on, 0.1, 5) == 20
    assert fading.fading_substeps(on, 0.1, 3) == 21
    assert fading.fading_substeps(fading.FadingConfig(False, 0.1, 0.01, 2.0, 0.0), 0.1, 5) == 5


def test_bubble_coverage_is_exact():
    starts = np.array([[0.013, np.inf], [0.095, 0.5]])
    edges = np.linspace(0.0, 0.1, 21)
    cover = fading.covered_fraction(starts, 0.02, edges)
    assert cover[0].sum() * 0.005 == pytest.approx(0.02)
    assert cover[1].sum() * 0.005 == pytest.approx(0.005)
    rng = np.random.default_rng(5)
    counts = [len(fading.bubble_event_starts(rng, 0.5, 100.0)) for _ in range(400)]
    assert np.mean(counts) == pytest.approx(50, abs=Z_1E5 * math.sqrt(50 / 400))


@pytest.mark.parametrize('chunk_s', [0.1, 1.7, 50.0])
def test_lazy_bubble_events_are_the_eager_draws(chunk_s):
    """Drawn chunk by chunk, a run's events are those drawn at once up to the horizon (the
    same generator, the same inter-arrival draws), and the ended ones are dropped."""
    rate, duration, horizon = 2.0, 0.02, 40.0
    eager = [fading.bubble_event_starts(np.random.default_rng(run), rate, horizon)
             for run in range(3)]
    lazy = fading.BubbleEvents([np.random.default_rng(run) for run in range(3)], rate,
                               duration, chunk_s)
    seen: list[set] = [set() for _ in range(3)]
    for k in range(int(horizon / 0.1)):
        table = lazy.window(k * 0.1, (k + 1) * 0.1)
        for row in range(3):
            starts = table[row][np.isfinite(table[row])]
            assert np.all(starts + duration > k * 0.1 - chunk_s - 0.1)  # ended ones dropped
            due = eager[row][(eager[row] < (k + 1) * 0.1)
                             & (eager[row] + duration > k * 0.1)]
            assert set(due) <= set(starts)
            seen[row].update(starts[starts < horizon])
    for row in range(3):
        assert sorted(seen[row]) == eager[row].tolist()
    assert lazy.table.shape[1] <= 4 * rate * (chunk_s + 0.2) + 4   # bounded, not the horizon
    with pytest.raises(ValueError, match='rate_per_s > 0'):
        fading.BubbleEvents([], 0.0, duration, 1.0)
