"""The field agents built from a scenario's hardware, robot A's and robot B's of each name.

The registry of record of every pair's name (these and the others) is
:mod:`uwoc_ros.core.control.agent_pairs`, which builds these through this module.

``make_field_agents(name, config)`` returns robot A's and robot B's agent for a validated
:class:`FieldConfig`: the reference agents (``oracle``, ``frozen``:
``reference_agents``), the anchor's re-implementation (``anchor``: ``control.anchor``, scan
slots 0 and 1, their constants) and our scanning estimator with its P controller
(``scanning``: ``control.scanning_agent``, slots 0 and 1). An agent knows its own hardware
(profiles, front end, gimbal) from the scenario, as a robot's configuration would; it never
sees the truth (except ``oracle``, by definition).

How ``scanning`` reads the scenario (docs/field.md, "Our estimator and the anchor in this world"):

* profiles: the Gaussian 1/e half-widths of LED and receiver (other patterns: ValueError);
* Vd noise: ``direct_voltage``: its noise std; ``photodiode``: the window-mean noise with no
  signal (``photodiode.vd_noise_std_v``, circuit and background shot noise) and the ADC's
  quantisation (step / sqrt 12) in quadrature;
* the offset of Vd that is not the other's LED (ambient and dark current): subtracted, as a
  calibrated dark level;
* fading: the relative std of the window-mean intensity (:func:`window_mean_relative_std`)
  as a multiplicative noise (``ScanningEkfConfig.relative_noise_std``);
* the signal the FEC limit needs, so that the scan never takes an aligned link under it (P2);
* the gimbal: the largest centre step is what the position servo reaches from rest within
  the part of the sample before Vd is read (:func:`servo_reach_rad`), at most 10°; where Vd
  is averaged over the whole sample (the servo moving), the filter takes the offset the
  encoders measured (mean of both ends of the sample) instead of the commanded one, and
  each robot sends the scan it measured and uses its own sample one sample late, with the
  other's measured scan (``ScanningAgentConfig.delayed_update``): the servo does not fly the
  commanded scan within a sample, so the commanded one biases the other's model;
* the tuning: the optional ``field.estimator.*`` keys (``field_schema.ESTIMATOR_SCHEMA``,
  :data:`ESTIMATOR_KEYS`) in place of the built-in values, checked against each other by
  :func:`estimator_tuning` (one line naming the key and the file).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from uwoc_ros.core.control.anchor import AnchorAgent, AnchorConfig
from uwoc_ros.core.control.reference_agents import make_reference_agent
from uwoc_ros.core.control.scanning_agent import (
    MESSAGE_WIDTH,
    ScanningAgent,
    ScanningAgentConfig,
)
from uwoc_ros.core.estimation.field_ekf import ScanningEkfConfig
from uwoc_ros.core.estimation.rate_bank import RateBankSettings
from uwoc_ros.core.world.field_schema import ESTIMATOR_PREFIX, FieldConfig, RobotConfig
from uwoc_ros.core.world.gimbal import BRAKING_MARGIN
from uwoc_ros.core.world.photodiode import on_current_for_ber, vd_noise_std_v

#: The agents configured here from the scenario's hardware (every pair's name, these and
#: the others, is registered in ``agent_pairs.AGENT_PAIRS``, the registry of record), and the
#: ones ``uwoc_sim`` runs when none is named.
FIELD_AGENT_NAMES = ('oracle', 'frozen', 'anchor', 'scanning')
DEFAULT_FIELD_AGENTS = ('oracle', 'frozen')
#: Our agent's largest centre step per sample whatever the gimbal (ScanningAgentConfig's).
SCANNING_MAX_STEP_RAD = ScanningAgentConfig().max_step_rad
#: Where Vd averages the whole sample while the servo moves (field.yaml; docs/estimator.md,
#: "Measured limits", 100-run probes from 10 and 30 deg): both robots on one slow 8-point
#: circle, robot 1 at half the speed (orthogonal over 16 samples; harmonic 3 is not flown by
#: this servo), control from the first sample and, with the link down, alternate blocks of 4
#: samples (not one scan period) for the two centres' moves.
MOVING_SERVO = {
    'scan_points': 8,
    'link_down_block': 4,
    'slot_harmonics': (1, 1),
    'slot_periods': (1, 2),
    'control_max_std_rad': math.radians(20.0),
}
#: With a multiplicative noise (fading: a scan of radius r learns ~ r^2 through it): a 4 deg
#: scan with the link down, 8 std (at most 6 deg) until the std is under the lock value,
#: then the floor (the error counts the scan).
FADING_SCAN = {
    'radius_link_down_rad': math.radians(4.0),
    'radius_std_factor': 8.0,
    'radius_max_rad': math.radians(6.0),
    'lock_std_rad': math.radians(0.4),
    'radius_min_rad': math.radians(0.3),
}

#: With fading on top (field.yaml), the robots take turns (``scan_patterns.turn_schedule``):
#: blocks of 16 samples, the last 4 to return to the centre, a slow 16-point circle of 14 deg
#: (flown by this servo; 10 deg before session 6) while the link is down and at most 14 deg
#: after, and a spiral search of 6 deg per sample and 10 deg between turns, advancing in the
#: own block only; once the link is up 16 std (not 8) up to 14 deg until the std is under
#: 0.5 deg (0.45 before session 6; docs/field.md, "Where the seconds go").
#: Measured against the simultaneous scans above: docs/estimator.md, "Turn-taking". These are
#: the built-in values of the ``field.estimator.turns.*`` keys (:data:`ESTIMATOR_KEYS`), which
#: a scenario may set (config/field.yaml does, with these values).
TURN_TAKING = {
    'turn_return_samples': 4,
    'link_down_block': 16,
    'scan_points': 16,
    'slot_periods': (1, 1),
    'radius_link_down_rad': math.radians(14.0),
    'radius_max_rad': math.radians(14.0),
    'search_step_rad': math.radians(6.0),
    'search_spacing_rad': math.radians(10.0),
    'radius_std_factor': 16.0,
    'lock_std_rad': math.radians(0.5),
}


#: The ``field.estimator.*`` keys (``field_schema.ESTIMATOR_SCHEMA``) and the
#: ``ScanningAgentConfig`` field each sets; the ``turns.*`` ones set :data:`TURN_TAKING`'s
#: entries (where the agent takes turns), the others apply everywhere.
ESTIMATOR_KEYS = {
    'turns.block_samples': 'link_down_block',
    'turns.return_samples': 'turn_return_samples',
    'turns.scan.points': 'scan_points',
    'turns.scan.slot_periods': 'slot_periods',
    'turns.scan.radius_link_down_rad': 'radius_link_down_rad',
    'turns.scan.radius_max_rad': 'radius_max_rad',
    'turns.scan.radius_std_factor': 'radius_std_factor',
    'turns.scan.lock_std_rad': 'lock_std_rad',
    'turns.search.step_rad': 'search_step_rad',
    'turns.search.spacing_rad': 'search_spacing_rad',
    'turns.max_step_rad': 'turn_max_step_rad',
    'turns.log_gain_std': 'turn_log_gain_std',
    'turns.two_way.radius_max_rad': 'two_way_radius_max_rad',
    'turns.two_way.uncertain_samples': 'two_way_uncertain_samples',
    'at_rest.scan.points': 'scan_points',
    'at_rest.scan.slot_harmonics': 'slot_harmonics',
    'at_rest.scan.slot_periods': 'slot_periods',
    'at_rest.scan.radius_std_factor': 'radius_std_factor',
    'at_rest.scan.radius_min_rad': 'radius_min_rad',
    'at_rest.scan.radius_max_rad': 'radius_max_rad',
    'at_rest.scan.radius_link_down_rad': 'radius_link_down_rad',
    'at_rest.scan.lock_std_rad': 'lock_std_rad',
    'at_rest.control.max_std_rad': 'control_max_std_rad',
    'scan.radius_resolution_rad': 'radius_resolution_rad',
    'control.gain': 'proportional_gain',
    'observability_window_samples': 'observability_window',
    'search.max_rad': 'search_max_rad',
    'search.block_samples': 'search_block',
    'link.lost_snr': 'lost_snr',
    'link.acquire_snr': 'acquire_snr',
    'link.lost_samples': 'lost_samples',
}


#: The ``field.estimator.rate_bank.*`` keys and the ``RateBankSettings`` field each sets (the
#: controlled agents' rate bank, ``scanning_*`` pairs only).
RATE_BANK_KEYS = {'rate_bank.' + name: name for name in (
    'enabled', 'pan_rates_rad_s', 'window_samples', 'temperature', 'gate_nis')}


def estimator_defaults() -> dict[str, object]:
    """Each ``field.estimator.*`` key's built-in value (the value of an absent key)."""
    base = ScanningAgentConfig()
    bank = RateBankSettings()
    return {**{ESTIMATOR_PREFIX + key: TURN_TAKING.get(name, getattr(base, name))
               if key.startswith('turns.') else getattr(base, name)
               for key, name in ESTIMATOR_KEYS.items()},
            **{ESTIMATOR_PREFIX + key: getattr(bank, name)
               for key, name in RATE_BANK_KEYS.items()}}


def rate_bank_settings(config: FieldConfig) -> RateBankSettings:
    """The controlled agents' rate bank from the ``field.estimator.rate_bank.*`` keys (the
    built-in value of an absent key)."""
    given = {RATE_BANK_KEYS[name[len(ESTIMATOR_PREFIX):]]: value
             for name, value in config.estimator
             if name[len(ESTIMATOR_PREFIX):] in RATE_BANK_KEYS}
    return dataclasses.replace(RateBankSettings(), **given)


def estimator_tuning(config: FieldConfig) -> dict[str, dict[str, object]]:
    """The entries of ``ScanningAgentConfig`` that the scenario's ``field.estimator.*`` keys
    give, by where they apply (``turns``, ``at_rest``, ``everywhere``), checked against each
    other (with the built-in value of an absent key).

    Raises
    ------
    ValueError
        One line naming the key and the file.
    """
    given = dict(config.estimator)
    merged = {**estimator_defaults(), **given}
    where = f' (in {config.source})' if config.source else ''

    def check(ok: bool, key: str, relation: str, other: str) -> None:
        name, other_name = ESTIMATOR_PREFIX + key, ESTIMATOR_PREFIX + other
        if not ok:
            raise ValueError(f'{name} = {merged[name]!r} must be {relation} {other_name} = '
                             f'{merged[other_name]!r}{where}')

    check(merged[ESTIMATOR_PREFIX + 'turns.return_samples']
          < merged[ESTIMATOR_PREFIX + 'turns.block_samples'], 'turns.return_samples', '<',
          'turns.block_samples')
    check(merged[ESTIMATOR_PREFIX + 'link.lost_snr']
          <= merged[ESTIMATOR_PREFIX + 'link.acquire_snr'], 'link.acquire_snr', '>=',
          'link.lost_snr')
    if merged[ESTIMATOR_PREFIX + 'turns.scan.radius_max_rad'] < FADING_SCAN['radius_min_rad']:
        raise ValueError(f'{ESTIMATOR_PREFIX}turns.scan.radius_max_rad must be >= the scan '
                         f'floor {FADING_SCAN["radius_min_rad"]!r} rad{where}')
    check(merged[ESTIMATOR_PREFIX + 'at_rest.scan.radius_min_rad']
          <= merged[ESTIMATOR_PREFIX + 'at_rest.scan.radius_max_rad'],
          'at_rest.scan.radius_max_rad', '>=', 'at_rest.scan.radius_min_rad')
    groups: dict[str, dict[str, object]] = {'turns': {}, 'at_rest': {}, 'everywhere': {}}
    for name, value in given.items():
        key = name[len(ESTIMATOR_PREFIX):]
        if key in RATE_BANK_KEYS:                # the controlled agents' (rate_bank_settings)
            continue
        group = key.split('.')[0] if key.split('.')[0] in groups else 'everywhere'
        groups[group][ESTIMATOR_KEYS[key]] = value
    return groups


def window_mean_relative_std(scintillation_index: float, coherence_time_s: float,
                             window_s: float, points: int = 2001) -> float:
    """Relative std of the mean of a lognormal intensity I = exp(X) over a window.

    X is Gauss-Markov with autocorrelation exp(-|tau| / tau_c) and var sigma_X^2 =
    ln(1 + sigma_I^2), so cov(I(t), I(t + tau)) = exp(sigma_X^2 e^(-|tau|/tau_c)) - 1 (E I = 1)
    and the variance of the window mean is (2 / W) int_0^W (1 - tau / W) cov(tau) dtau
    (trapezoid rule on ``points`` nodes).

    Raises
    ------
    ValueError
        If the index is negative or the times are not positive.
    """
    if not (scintillation_index >= 0 and coherence_time_s > 0 and window_s > 0):
        raise ValueError('window_mean_relative_std: need scintillation_index >= 0 and positive '
                         f'times, got {scintillation_index!r}, {coherence_time_s!r}, '
                         f'{window_s!r}')
    sigma_x2 = math.log1p(scintillation_index)
    tau = np.linspace(0.0, window_s, points)
    integrand = (1.0 - tau / window_s) * np.expm1(sigma_x2 * np.exp(-tau / coherence_time_s))
    integral = float(np.sum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(tau)))
    return math.sqrt(max(2.0 * integral / window_s, 0.0))


def servo_reach_rad(accel_limit_rad_per_s2, rate_limit_rad_per_s, time_s: float) -> float:
    """Largest rest-to-rest move of the position servo within ``time_s`` (rad), worst axis:
    bang-bang at the braking acceleration b = 0.9 a_max, b t^2 / 4, or with the rate limit
    binding, w (t - w / b)."""
    if time_s <= 0:
        return 0.0
    brake = BRAKING_MARGIN * np.asarray(accel_limit_rad_per_s2, dtype=float)
    rate = np.asarray(rate_limit_rad_per_s, dtype=float)
    reach = np.where(brake * time_s / 2.0 <= rate, brake * time_s ** 2 / 4.0,
                     rate * (time_s - rate / brake))
    return float(np.min(reach))


def _gaussian_width(robot: RobotConfig, part: str) -> float:
    pattern = getattr(robot, part)
    if pattern.pattern != 'gaussian':
        raise ValueError(f'the scanning agent needs Gaussian profiles: field.{part}.pattern is '
                         f'{pattern.pattern!r}')
    return pattern.width_rad


def scanning_agent_config(config: FieldConfig, robot: int) -> ScanningAgentConfig:
    """Our agent's configuration for robot ``robot`` (0: A, 1: B) from its hardware."""
    hw = config.robots[robot]
    fe = hw.front_end
    background_a = fe.responsivity_a_per_w * config.background_power_w
    window_s = min(fe.vd_window_s, config.sample_period_s)
    if fe.model == 'direct_voltage':
        noise_v, offset_v = fe.vd_noise_std_v, 0.0
        required_v = fe.vd_gain_v_per_a * on_current_for_ber(fe, config.fec_ber_limit)
    else:
        noise_v = float(vd_noise_std_v(fe, 0.0, background_a, window_s))
        offset_v = fe.vd_gain_v_per_a * (background_a + fe.dark_current_a)
        required_v = 0.5 * fe.vd_gain_v_per_a * on_current_for_ber(fe, config.fec_ber_limit,
                                                                   background_a)
    if fe.adc_bits > 0:
        noise_v = math.hypot(noise_v, fe.adc_full_scale_v / 2 ** fe.adc_bits / math.sqrt(12.0))
    relative = (window_mean_relative_std(config.fading.scintillation_index,
                                         config.fading.coherence_time_s, window_s)
                if config.fading.enabled else 0.0)
    ekf = ScanningEkfConfig(noise_std_v=max(noise_v, 1e-12),
                            receiver_width_rad=_gaussian_width(hw, 'receiver'),
                            # the LED whose profile this robot's photodiode sees: the other's
                            led_width_rad=_gaussian_width(config.robots[1 - robot], 'led'),
                            sample_period_s=config.sample_period_s,
                            relative_noise_std=relative)
    moving_s = config.sample_period_s - hw.gimbal.command_latency_s - (
        window_s if window_s < config.sample_period_s else 0.0)
    reach = servo_reach_rad(hw.gimbal.accel_limit_rad_per_s2, hw.gimbal.rate_limit_rad_per_s,
                            moving_s)
    # Vd averaged while the servo moves: take where the encoders say it pointed
    measured = 0.5 if window_s >= config.sample_period_s else None
    tuning = estimator_tuning(config)
    moving = tuning['at_rest'] if measured is None else dict(MOVING_SERVO, **(
        {**FADING_SCAN, **TURN_TAKING, **tuning['turns']} if relative > 0 else {}))
    try:
        return ScanningAgentConfig(**{**moving, **tuning['everywhere']},
                                   scan_slot=robot, signal_offset_v=offset_v,
                                   measured_offset_weight=measured,
                                   delayed_update=measured is not None,
                                   required_signal_v=required_v,
                                   max_step_rad=min(SCANNING_MAX_STEP_RAD, max(reach, 1e-6)),
                                   ekf=ekf)
    except ValueError as error:
        if not config.estimator:
            raise
        where = f' (in {config.source})' if config.source else ''
        raise ValueError(f'{ESTIMATOR_PREFIX}*{where}: {error}') from error


def make_field_agents(name: str, config: FieldConfig) -> list:
    """Robot A's and robot B's agent of ``name`` (one of :data:`FIELD_AGENT_NAMES`).

    Raises
    ------
    ValueError
        For an unknown name, or a scenario the agent cannot work in (naming the key).
    """
    if name == 'scanning':
        return [ScanningAgent(scanning_agent_config(config, i), config.message_slots)
                for i in (0, 1)]
    if name == 'anchor':
        return [AnchorAgent(AnchorConfig(scan_slot=i, sample_period_s=config.sample_period_s,
                                         message_width=config.message_slots))
                for i in (0, 1)]
    if name in ('oracle', 'frozen'):
        return [make_reference_agent(name, config.sample_period_s,
                                     robot.gimbal.rate_limit_rad_per_s,
                                     robot.gimbal.accel_limit_rad_per_s2, config.message_slots,
                                     robot.gimbal.joint_lower_rad, robot.gimbal.joint_upper_rad)
                for robot in config.robots]
    raise ValueError(f'unknown field agent {name!r}; known: {", ".join(FIELD_AGENT_NAMES)}')


__all__ = ['DEFAULT_FIELD_AGENTS', 'ESTIMATOR_KEYS', 'FIELD_AGENT_NAMES', 'MESSAGE_WIDTH',
           'RATE_BANK_KEYS', 'estimator_defaults', 'estimator_tuning', 'make_field_agents',
           'rate_bank_settings', 'scanning_agent_config', 'servo_reach_rad',
           'window_mean_relative_std']
