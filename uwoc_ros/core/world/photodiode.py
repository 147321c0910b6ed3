"""Photodiode receiver front end: currents, noise, OOK bit errors, the window-mean voltage Vd.

Two front ends (``model``):

* ``photodiode``: a PIN photodiode and transimpedance amplifier (TIA). The LED sends NRZ OOK
  (LED on for a 1, off for a 0; DC-balanced line code, so the mean optical power over a sample
  is half the on-level exactly). With the on-level photocurrent I₁ = ℛ P_on, background
  I_b = ℛ P_b and dark current I_d, the noise variances of a 1 and of a 0 in the noise
  bandwidth B are (shot, then thermal of the feedback resistor R_F and the amplifier's input
  current noise i_n)::

      σ₁² = 2 q (I₁ + I_b + I_d) B + (4 k T / R_F + i_n²) B
      σ₀² = 2 q (I_b + I_d) B + (4 k T / R_F + i_n²) B

  The decision threshold is optimal, so Q = I₁ / (σ₁ + σ₀) and the bit-error probability is
  BER = Q(Q) = ½ erfc(Q / √2) (Agrawal, *Fiber-Optic Communication Systems*, §4.5.1). The
  electrical SNR reported is Q², in dB 20 log₁₀ Q (HD-FEC 3.8e-3 ⇔ Q = 2.67, 8.5 dB).
  Vd is the window mean of the TIA output through an RSSI stage of gain ``post_gain``:
  Vd = R_F · post_gain · (I₁/2 + I_b + I_d) + noise, then the ADC (quantisation, saturation).
  The noise of a mean over T of white noise of one-sided density N is N / (2T).
* ``direct_voltage``: the anchor's simulation front end: Vd = R_F · post_gain · ℛ · P_on (the
  LED is read as a continuous source) plus Gaussian noise of ``vd_noise_std_v``; the bits see
  a per-bit noise ``bit_noise_std_v`` on both levels, so Q = V₁ / (2 σ_bit).

Every function broadcasts over runs and sub-steps; currents in A, voltages in V.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy.special import erfc, ndtri

ELECTRON_CHARGE_C = 1.602176634e-19  # q (exact, SI 2019)
BOLTZMANN_J_PER_K = 1.380649e-23     # k (exact, SI 2019)
FRONT_END_MODELS = ('photodiode', 'direct_voltage')
#: Mean error count up to which bit errors are drawn by exact inversion of the binomial CDF;
#: above it, by the Cornish–Fisher (skewness-corrected) normal quantile.
EXACT_BINOMIAL_MEAN = 40.0
#: Q factor at which :class:`BerTable` ends: beyond it the BER is 0 (error < Q(9.5) = 1.1e-21).
BER_TABLE_MAX_Q = 9.5
#: Step of :class:`BerTable` in Q (at most): linear interpolation of Q(q) then errs by at most
#: h² q² / 8 relative (< 1e-6 up to the end of the table; measured in the tests).
BER_TABLE_STEP_Q = 2.5e-4
#: The open interval a uniform is clipped to (the extreme doubles inside (0, 1)).
UNIFORM_MIN = float(np.nextafter(0.0, 1.0))
UNIFORM_MAX = float(np.nextafter(1.0, 0.0))
_INV_SQRT2 = 1.0 / math.sqrt(2.0)


@dataclass(frozen=True)
class FrontEndConfig:
    """Receiver front end of one robot (see the module docstring for the equations).

    Attributes
    ----------
    model : str
        ``photodiode`` or ``direct_voltage``.
    responsivity_a_per_w : float
        ℛ, photocurrent per received optical watt.
    transimpedance_ohm : float
        R_F: TIA gain (V/A) and the resistor whose thermal noise 4kT/R_F counts.
    post_gain : float
        Gain of the RSSI stage between the TIA and the Vd ADC (V/V).
    bandwidth_hz : float
        Noise bandwidth B of the data path.
    dark_current_a : float
        I_d.
    amplifier_noise_a_per_sqrt_hz : float
        i_n, the TIA's input-referred current noise density.
    temperature_k : float
        T of the feedback resistor.
    adc_bits : int
        Resolution of the Vd ADC (0: no quantisation).
    adc_full_scale_v : float
        Vd ADC range [0, full scale]; above it the ADC saturates.
    vd_window_s : float
        Vd is the mean over the last ``vd_window_s`` of each sample (the whole sample for an
        RSSI averaging over it; a short window at the end for a reading taken at rest after
        the gimbal moved, as the anchor's simulation).
    vd_noise_std_v : float
        ``direct_voltage`` only: additive noise on Vd.
    bit_noise_std_v : float
        ``direct_voltage`` only: noise on each bit decision.
    """

    model: str
    responsivity_a_per_w: float
    transimpedance_ohm: float
    post_gain: float
    bandwidth_hz: float
    dark_current_a: float
    amplifier_noise_a_per_sqrt_hz: float
    temperature_k: float
    adc_bits: int
    adc_full_scale_v: float
    vd_window_s: float
    vd_noise_std_v: float = 0.0
    bit_noise_std_v: float = 0.0

    @property
    def vd_gain_v_per_a(self) -> float:
        """Volts of Vd per ampere of photocurrent: R_F × post_gain."""
        return self.transimpedance_ohm * self.post_gain

    @property
    def circuit_noise_a2_per_hz(self) -> float:
        """One-sided current-noise density of the circuit, 4kT/R_F + i_n², A²/Hz."""
        return (4.0 * BOLTZMANN_J_PER_K * self.temperature_k / self.transimpedance_ohm
                + self.amplifier_noise_a_per_sqrt_hz ** 2)


def noise_std_a(front_end: FrontEndConfig, signal_current_a, offset_current_a):
    """σ of one bit level: √((2q(I_s + I_b + I_d) + 4kT/R_F + i_n²) B), A.

    ``signal_current_a`` is I₁ for a 1 and 0 for a 0; ``offset_current_a`` is I_b (the dark
    current is added here).
    """
    total = np.asarray(signal_current_a) + offset_current_a + front_end.dark_current_a
    return np.sqrt((2.0 * ELECTRON_CHARGE_C * total + front_end.circuit_noise_a2_per_hz)
                   * front_end.bandwidth_hz)


def q_factor(front_end: FrontEndConfig, on_current_a, background_current_a=0.0):
    """OOK Q factor: I₁ / (σ₁ + σ₀) (photodiode) or V₁ / (2 σ_bit) (direct voltage)."""
    on = np.maximum(np.asarray(on_current_a, dtype=float), 0.0)
    if front_end.model == 'direct_voltage':
        return on * front_end.vd_gain_v_per_a / (2.0 * front_end.bit_noise_std_v)
    sigma_0 = float(noise_std_a(front_end, 0.0, background_current_a))
    sigma_1 = np.sqrt(sigma_0 * sigma_0 + 2.0 * ELECTRON_CHARGE_C * front_end.bandwidth_hz * on)
    return on / (sigma_1 + sigma_0)


def ook_ber(q):
    """Bit-error probability of OOK at Q factor q: Q(q) = ½ erfc(q/√2)."""
    return 0.5 * erfc(np.asarray(q, dtype=float) * _INV_SQRT2)


class BerTable:
    """OOK BER as a function of the on-level current, tabulated (linear interpolation).

    ``ook_ber(q_factor(front_end, I, I_b))`` costs an erfc, a square root and a division per
    element; the table costs two gathers and a multiply-add. The grid is uniform in I₁ with a
    step of :data:`BER_TABLE_STEP_Q` in Q at most (dQ/dI₁ ≤ 1 / (2σ₀), or V/A / (2 σ_bit) for
    the direct voltage model) up to Q = :data:`BER_TABLE_MAX_Q`; above it the BER is 0 (an
    absolute error below Q(9.5) = 1.1e-21).

    Parameters
    ----------
    front_end : FrontEndConfig
    background_current_a : float
        I_b.
    """

    def __init__(self, front_end: FrontEndConfig, background_current_a: float = 0.0) -> None:
        if front_end.model == 'direct_voltage':
            q_per_a = front_end.vd_gain_v_per_a / (2.0 * front_end.bit_noise_std_v)
        else:
            q_per_a = 1.0 / (2.0 * float(noise_std_a(front_end, 0.0, background_current_a)))
        end_a = on_current_for_ber(front_end, float(ndtr_upper(BER_TABLE_MAX_Q)),
                                   background_current_a)
        self.step_a = BER_TABLE_STEP_Q / q_per_a
        self.points = int(math.ceil(end_a / self.step_a)) + 2  # the last node is past Q = 9.5
        self.values = ook_ber(q_factor(front_end, np.arange(self.points) * self.step_a,
                                       background_current_a))
        self.values[-1] = 0.0  # the last node (Q ≥ 9.5) and beyond: 0
        self.slopes = np.append(np.diff(self.values), 0.0)
        self.inverse_step = 1.0 / self.step_a

    def window_mean(self, on_current_a: np.ndarray, work: np.ndarray | None = None,
                    index: np.ndarray | None = None) -> np.ndarray:
        """Mean BER along the last axis of ``on_current_a`` (e.g. (R, M) → (R,)).

        ``work`` (float) and ``index`` (intp) of the same shape are scratch buffers (allocated
        when not given); the input is not changed.
        """
        work = np.empty(on_current_a.shape) if work is None else work
        index = np.empty(on_current_a.shape, dtype=np.intp) if index is None else index
        np.multiply(on_current_a, self.inverse_step, out=work)
        np.clip(work, 0.0, self.points - 1, out=work)
        np.copyto(index, work, casting='unsafe')      # floor (work ≥ 0)
        work -= index                                 # fraction of the step
        work *= self.slopes.take(index)
        work += self.values.take(index)
        return work.mean(axis=-1)


def ndtr_upper(q: float) -> float:
    """Upper tail Q(q) = ½ erfc(q/√2) of the standard normal (scalar)."""
    return 0.5 * math.erfc(q * _INV_SQRT2)


def snr_db(q):
    """Electrical SNR Q² in dB, 20 log₁₀ Q (−inf for no signal)."""
    with np.errstate(divide='ignore'):
        return 20.0 * np.log10(np.asarray(q, dtype=float))


def on_current_for_ber(front_end: FrontEndConfig, ber: float,
                       background_current_a: float = 0.0) -> float:
    """On-level photocurrent I₁ at which the OOK BER equals ``ber`` (closed form).

    Photodiode: I₁ − Q σ₀ = Q σ₁ squared gives I₁ = 2 Q σ₀ + 2 q B Q² (σ₁² − σ₀² = 2 q I₁ B).
    Direct voltage: V₁ = 2 Q σ_bit, I₁ = V₁ / (R_F post_gain).
    """
    if not 0.0 < ber < 0.5:
        raise ValueError(f'target BER must be in (0, 0.5), got {ber!r}')
    q = float(-ndtri(ber))
    if front_end.model == 'direct_voltage':
        return 2.0 * q * front_end.bit_noise_std_v / front_end.vd_gain_v_per_a
    sigma_0 = float(noise_std_a(front_end, 0.0, background_current_a))
    return 2.0 * q * sigma_0 + 2.0 * ELECTRON_CHARGE_C * front_end.bandwidth_hz * q * q


def vd_signal_v(front_end: FrontEndConfig, mean_on_current_a, background_current_a=0.0):
    """Noise-free window-mean Vd for a window-mean on-level current (before the ADC)."""
    mean_on = np.asarray(mean_on_current_a, dtype=float)
    if front_end.model == 'direct_voltage':
        return front_end.vd_gain_v_per_a * mean_on
    return front_end.vd_gain_v_per_a * (0.5 * mean_on + background_current_a
                                        + front_end.dark_current_a)


def vd_noise_std_v(front_end: FrontEndConfig, mean_on_current_a, background_current_a,
                   window_s: float):
    """Std of the window-mean Vd: √((q I_mean + (4kT/R_F + i_n²)/2) / T) × R_F post_gain."""
    if front_end.model == 'direct_voltage':
        return np.full(np.shape(mean_on_current_a), front_end.vd_noise_std_v)
    mean_current = (0.5 * np.asarray(mean_on_current_a, dtype=float) + background_current_a
                    + front_end.dark_current_a)
    variance = (ELECTRON_CHARGE_C * mean_current
                + 0.5 * front_end.circuit_noise_a2_per_hz) / window_s
    return front_end.vd_gain_v_per_a * np.sqrt(variance)


def adc(front_end: FrontEndConfig, volts) -> tuple[np.ndarray, np.ndarray]:
    """Quantise and clip to the ADC: codes 0 … 2ᵇ − 1 of LSB = full scale / 2ᵇ.

    Returns
    -------
    volts : ndarray
        The converted voltage (unchanged if ``adc_bits`` is 0, only clipped at 0 then).
    saturated : ndarray of bool
        The input was at or above the top code (or below 0).
    """
    volts = np.asarray(volts, dtype=float)
    if front_end.adc_bits == 0:
        return np.maximum(volts, 0.0), volts < 0.0
    top = 2 ** front_end.adc_bits - 1
    lsb = front_end.adc_full_scale_v / 2 ** front_end.adc_bits
    codes = np.rint(volts / lsb)
    saturated = (codes > top) | (codes < 0)
    return np.clip(codes, 0, top) * lsb, saturated


def bits_per_sample(data_rate_bit_per_s: float, sample_period_s: float) -> int:
    """Bits sent in one sample, ⌊R_b Δ⌋ (at least 1)."""
    return max(1, int(math.floor(data_rate_bit_per_s * sample_period_s + 1e-9)))


def binomial_from_uniform(uniform, trials: int, probability) -> np.ndarray:
    """Binomial(n, p) counts as the quantile of given uniforms (vectorised, one per element).

    Drawing by the quantile of a uniform that the world pre-draws keeps the random streams
    independent of the state (common random numbers between agents: a better BER gives fewer
    errors from the same uniform). For a mean n·min(p, 1−p) ≤ :data:`EXACT_BINOMIAL_MEAN` the
    CDF is inverted exactly (pmf recursion); above it the Cornish–Fisher quantile
    μ + σ (z + γ (z² − 1)/6), γ = (1 − 2p)/σ, z = Φ⁻¹(u), is rounded (its CDF error is of order
    1/μ; checked against the exact binomial in the tests).

    Parameters
    ----------
    uniform : array_like
        u in [0, 1] (0 and 1 read as the nearest doubles inside).
    trials : int
        n.
    probability : array_like
        p in [0, 1], same shape as ``uniform``.
    """
    from uwoc_ros.core.world.kernels import binomial_exact_counts

    u = np.asarray(uniform, dtype=float)
    p = np.clip(np.asarray(probability, dtype=float), 0.0, 1.0)
    shape = np.broadcast_shapes(u.shape, p.shape)
    u_flat = np.ascontiguousarray(np.broadcast_to(u, shape)).reshape(-1)
    p_flat = np.ascontiguousarray(np.broadcast_to(p, shape)).reshape(-1)
    counts = np.empty(u_flat.shape)
    big = np.empty(u_flat.shape, dtype=bool)
    # the exact inversion (p = 0 gives 0 errors: its CDF is 1 from k = 0, above any u < 1),
    # compiled: one pass per element along k
    binomial_exact_counts(u_flat, p_flat, trials, EXACT_BINOMIAL_MEAN, UNIFORM_MIN,
                          UNIFORM_MAX, counts, big)
    if big.any():
        p_big, u_big = p_flat[big], u_flat[big]
        flip = p_big > 0.5
        p_low = np.where(flip, 1.0 - p_big, p_big)
        # a u of exactly 0 or 1 (a float32 normal's ndtr rounds there beyond ≈ 5.4σ) is read
        # as the nearest interior double, so that Φ⁻¹(u) stays finite
        u_low = np.clip(np.where(flip, 1.0 - u_big, u_big), UNIFORM_MIN, UNIFORM_MAX)
        mu = trials * p_low
        sigma = np.sqrt(mu * (1.0 - p_low))
        z = ndtri(u_low)
        gamma = (1.0 - 2.0 * p_low) / sigma
        cornish_fisher = np.clip(np.floor(mu + sigma * (z + gamma * (z * z - 1.0) / 6.0) + 0.5),
                                 0, trials)
        counts[big] = np.where(flip, trials - cornish_fisher, cornish_fisher)
    return counts.astype(np.int64).reshape(shape)
