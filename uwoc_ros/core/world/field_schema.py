"""The field world's scenario parameters (``field.*``): schema, validation, config dataclasses.

Every key carries its type, SI unit and range (:class:`ParamSpec`); a params file with
``world.model: field`` must give all of them (``config/field.yaml``, ``config/tan.yaml``).
The hardware (``field.led``, ``field.receiver``, ``field.frontend``, ``field.gimbal``,
``field.imu``: :data:`HARDWARE_GROUPS`) is shared by both robots unless a robot has its own
value: any hardware key may also be given as ``field.robot_a.<group>.<key>`` or
``field.robot_b.<group>.<key>`` (:data:`ROBOT_HARDWARE_SCHEMA`: the same type, unit and range),
which sets it for that robot alone. The scanning estimator's tuning (``field.estimator.*``:
:data:`ESTIMATOR_SCHEMA`) is optional: an absent key is the agent's built-in value. Each robot
has its own motion (``field.robot_a.motion``, ``field.robot_b.motion``). An unknown key is
refused with a one-line error naming it. Angles are radians (REP-103); the files give degrees
in comments.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
import difflib
import math
from typing import Any

from uwoc_ros.core.schema import ParamSpec
from uwoc_ros.core.world.fading import BubbleConfig, FadingConfig
from uwoc_ros.core.world.gimbal import INITIAL_ERROR_DIRECTIONS, GimbalConfig
from uwoc_ros.core.world.optics import LED_PATTERNS, RECEIVER_PATTERNS
from uwoc_ros.core.world.photodiode import FRONT_END_MODELS, FrontEndConfig
from uwoc_ros.core.world.trajectories import MOTION_KINDS, MotionConfig, SwayConfig
from uwoc_ros.core.world.water import WATER_TYPE_NAMES, attenuation_coefficient_per_m

PREFIX = 'field.'
ROBOT_NAMES = ('robot_a', 'robot_b')


def _num(name: str, description: str, unit: str = '-', low: float | None = 0.0,
         high: float | None = None, positive: bool = False, kind: str = 'double',
         length: int | None = None) -> ParamSpec:
    return ParamSpec(PREFIX + name, kind, description, unit, min_value=low, max_value=high,
                     length=length, exclusive_min=positive)


def _choice(name: str, description: str, choices: tuple[str, ...]) -> ParamSpec:
    return ParamSpec(PREFIX + name, 'string', description, '-', choices=choices)


def _flag(name: str, description: str) -> ParamSpec:
    return ParamSpec(PREFIX + name, 'bool', description)


def _motion_specs(robot: str) -> tuple[ParamSpec, ...]:
    m = f'{robot}.motion.'
    return (
        _choice(m + 'kind', f'{robot} base motion', MOTION_KINDS),
        _num(m + 'position_m', 'start position (world frame)', 'm', None, length=3,
             kind='double_array'),
        _num(m + 'velocity_m_per_s', 'velocity of constant_velocity', 'm/s', None, length=3,
             kind='double_array'),
        _num(m + 'circle_centre_m', 'centre of circle (horizontal plane)', 'm', None, length=3,
             kind='double_array'),
        _num(m + 'rate_rad_per_s', 'angular rate of circle / los_turn; peak rate of '
             'los_sinusoid', 'rad/s', None),
        _num(m + 'period_s', 'period of los_sinusoid', 's', positive=True),
        _num(m + 'attitude_rpy_rad', 'start attitude [roll, pitch, yaw]', 'rad', None,
             length=3, kind='double_array'),
        _num(m + 'yaw_rate_rad_per_s', 'constant yaw rate of the body', 'rad/s', None),
        ParamSpec(PREFIX + m + 'waypoints_csv', 'string',
                  'CSV of t, x, y, z[, roll, pitch, yaw] rows for waypoints (relative to the '
                  'params file; empty: none)', '-'),
        _num(m + 'sway.amplitude_m', 'sinusoidal sway amplitude per axis', 'm', length=3,
             kind='double_array'),
        _num(m + 'sway.period_s', 'sway period per axis (0: none)', 's', length=3,
             kind='double_array'),
        _num(m + 'sway.ou_std_m', 'Ornstein–Uhlenbeck sway std per axis', 'm', length=3,
             kind='double_array'),
        _num(m + 'sway.ou_time_constant_s', 'OU time constant', 's', positive=True),
        _num(m + 'sway.amplitude_rad', 'sinusoidal attitude sway per axis', 'rad', length=3,
             kind='double_array'),
        _num(m + 'sway.ou_std_rad', 'OU attitude sway std per axis', 'rad', length=3,
             kind='double_array'),
    )


FIELD_SCHEMA: tuple[ParamSpec, ...] = (
    _num('geometry_substeps', 'Q: gimbal/geometry sub-steps per sample', '-', 1, 1000,
         kind='integer'),
    _num('messages.slots', 'length of a robot-to-robot message', '-', 1, 1024, kind='integer'),
    _choice('water.type', 'water type (core/world/water.py) or custom', WATER_TYPE_NAMES),
    _num('water.attenuation_per_m', 'c when water.type is custom', '1/m'),
    _num('link.data_rate_bit_per_s', 'OOK data rate', 'bit/s', positive=True),
    _num('link.fec_ber_limit', 'HD-FEC limit: a sample delivers if its counted BER is under',
         '-', 0.0, 0.5, positive=True),
    _num('ambient.background_power_w', 'ambient light received by each photodiode', 'W'),
    _flag('fading.enabled', 'lognormal turbulence fading'),
    _num('fading.scintillation_index', 'σ_I²', '-'),
    _num('fading.coherence_time_s', 'τc, 1/e time of the log-intensity', 's', positive=True),
    _num('fading.points_per_coherence_time', 'simulation points per τc', '-', positive=True),
    _num('fading.direction_correlation', 'correlation of the A→B and B→A fades', '-', 0.0,
         1.0),
    _flag('bubbles.enabled', 'bubble dropouts'),
    _num('bubbles.rate_per_s', 'mean events per second', '1/s'),
    _num('bubbles.duration_s', 'length of one event', 's', positive=True),
    _num('bubbles.depth_db', 'power loss during an event', 'dB'),
    _flag('bubbles.shared', 'one event process for both directions'),
    _choice('led.pattern', 'LED angular pattern', LED_PATTERNS),
    _num('led.width_rad', 'gaussian: 1/e half-width w of exp(−(ψ/w)²)', 'rad', positive=True),
    _num('led.lambertian_order', 'lambertian: order m of cosᵐ', '-', positive=True),
    _num('led.intensity_w_per_sr', 'on-axis radiant intensity with the LED on', 'W/sr',
         positive=True),
    _choice('receiver.pattern', 'receiver angular response', RECEIVER_PATTERNS),
    _num('receiver.width_rad', 'gaussian: 1/e half-width', 'rad', positive=True),
    _num('receiver.lambertian_order', 'lambertian: order m', '-', positive=True),
    _num('receiver.fov_rad', 'cosine_fov: field-of-view half-angle', 'rad', positive=True,
         high=math.pi / 2),
    _num('receiver.area_m2', 'collecting area A_rx', 'm²', positive=True),
    _choice('frontend.model', 'receiver front end', FRONT_END_MODELS),
    _num('frontend.responsivity_a_per_w', 'ℛ', 'A/W', positive=True),
    _num('frontend.transimpedance_ohm', 'R_F: TIA gain and thermal-noise resistor', 'Ω',
         positive=True),
    _num('frontend.post_gain', 'RSSI stage gain before the Vd ADC', 'V/V', positive=True),
    _num('frontend.bandwidth_hz', 'noise bandwidth B of the data path', 'Hz', positive=True),
    _num('frontend.dark_current_a', 'I_d', 'A'),
    _num('frontend.amplifier_noise_a_per_sqrt_hz', 'TIA input current noise i_n', 'A/√Hz'),
    _num('frontend.temperature_k', 'temperature of R_F', 'K', positive=True),
    _num('frontend.adc_bits', 'Vd ADC resolution (0: none)', 'bit', 0, 32, kind='integer'),
    _num('frontend.adc_full_scale_v', 'Vd ADC range [0, full scale]', 'V', positive=True),
    _num('frontend.vd_window_s', 'Vd: mean over the last vd_window_s of each sample (≤ Δ, '
         'rounded to the channel sub-steps)', 's', positive=True),
    _num('frontend.vd_noise_std_v', 'direct_voltage: noise on Vd', 'V'),
    _num('frontend.bit_noise_std_v', 'direct_voltage: noise on each bit decision', 'V'),
    _num('gimbal.rate_limit_rad_per_s', 'rate limit [pan, tilt]', 'rad/s', length=2,
         kind='double_array', positive=True),
    _num('gimbal.accel_limit_rad_per_s2', 'acceleration limit [pan, tilt]', 'rad/s²',
         length=2, kind='double_array', positive=True),
    _num('gimbal.joint_lower_rad', 'joint lower limits [pan, tilt]', 'rad', None, length=2,
         kind='double_array'),
    _num('gimbal.joint_upper_rad', 'joint upper limits [pan, tilt]', 'rad', None, length=2,
         kind='double_array'),
    _num('gimbal.command_latency_s', 'delay from command to motion (rounded to Δ/Q)', 's'),
    _num('gimbal.encoder_noise_std_rad', 'encoder noise', 'rad'),
    _num('gimbal.encoder_resolution_rad', 'encoder quantisation step (0: none)', 'rad'),
    _num('gimbal.initial_error_rad', 'start pointing error of each robot', 'rad', 0.0,
         math.pi / 2),
    _choice('gimbal.initial_error_direction', 'direction of the start error',
            INITIAL_ERROR_DIRECTIONS),
    _num('imu.gyro_noise_std_rad_per_s', 'gyro noise of one sample (mean rate)', 'rad/s'),
    _num('imu.gyro_bias_std_rad_per_s', 'std of the constant gyro bias per run', 'rad/s'),
    *_motion_specs('robot_a'),
    *_motion_specs('robot_b'),
    _num('scoring.error_threshold_rad', 'acquisition: both robots under this error', 'rad',
         positive=True),
    _num('scoring.acquisition_window_s', 'acquisition: length of the first good window', 's',
         positive=True),
    _num('scoring.divergence_rad', 'divergence: error above this throughout the final part',
         'rad', positive=True),
    _num('scoring.final_fraction', 'final part of the run for the error figures', '-',
         positive=True, high=1.0),
    _num('scoring.lock_deadline_s', 'runs not locked by then count as unavailable from then',
         's', positive=True),
)

FIELD_SCHEMA_BY_NAME: dict[str, ParamSpec] = {spec.name: spec for spec in FIELD_SCHEMA}

#: Prefix of the scanning estimator's tuning keys (optional; absent: the agent's default,
#: ``core/control/field_agents.py``, which also checks the keys against each other).
ESTIMATOR_PREFIX = PREFIX + 'estimator.'
_TURNS = 'turn-taking only: '
_AT_REST = 'servo at rest when Vd is read only (tan.yaml): '
_BANK = 'scanning_* pairs (our estimator + a field controller), the rate bank: '


def _est(name: str, description: str, unit: str = '-', low: float | None = 0.0,
         high: float | None = None, positive: bool = False, kind: str = 'double',
         length: int | None = None) -> ParamSpec:
    return _num('estimator.' + name, description, unit, low, high, positive, kind, length)


#: The scanning estimator's tuning (``scanning`` agent; docs/field.md): optional keys, each
#: the value the agent takes in place of its built-in one. ``turns.*`` apply only where the
#: agent takes turns (Vd averaged over the whole sample and fading on, as in field.yaml),
#: ``at_rest.*`` only where the servo is at rest when Vd is read (tan.yaml).
ESTIMATOR_SCHEMA: tuple[ParamSpec, ...] = (
    _est('turns.block_samples', _TURNS + 'samples of one turn (scan_patterns.turn_schedule)',
         'samples', 1, 10000, kind='integer'),
    _est('turns.return_samples', _TURNS + 'samples at the end of a turn spent returning to the '
         'centre (< turns.block_samples)', 'samples', 0, 10000, kind='integer'),
    _est('turns.scan.points', _TURNS + 'points of one scan circle', 'samples', 3, 10000,
         kind='integer'),
    _est('turns.scan.slot_periods', _TURNS + 'circle periods of slot 0 and 1 (P1)', '-', 1,
         100, kind='integer_array', length=2),
    _est('turns.scan.radius_link_down_rad', _TURNS + 'scan radius with the link down', 'rad',
         high=math.pi / 2, positive=True),
    _est('turns.scan.radius_max_rad', _TURNS + 'largest scan radius (P2)', 'rad',
         high=math.pi / 2, positive=True),
    _est('turns.scan.radius_std_factor', _TURNS + 'scan radius per angle std (P2)', '-'),
    _est('turns.scan.lock_std_rad', _TURNS + 'angle std under which the scan drops to its '
         'floor (P2; 0: never)', 'rad', high=math.pi / 2),
    _est('turns.search.step_rad', _TURNS + 'spiral search: arc per sample (P3)', 'rad',
         high=math.pi, positive=True),
    _est('turns.search.spacing_rad', _TURNS + 'spiral search: spacing of the turns (P3)',
         'rad', high=math.pi, positive=True),
    _est('turns.max_step_rad', _TURNS + 'largest centre step per sample in an active turn',
         'rad', high=math.pi / 2, positive=True),
    _est('turns.log_gain_std', _TURNS + 'std added to the log gain at the start of an own '
         'turn with the link down', '-'),
    _est('turns.two_way.radius_max_rad', _TURNS + 'two-way rule (heard bit, needs '
         'field.messages.slots >= 6): largest scan radius once a message arrives (0: off)',
         'rad', high=math.pi / 2),
    _est('turns.two_way.uncertain_samples', _TURNS + 'two-way rule: samples after a two-way '
         'one in which a sample without a message is not used', 'samples', 1, 10000,
         kind='integer'),
    _est('at_rest.scan.points', _AT_REST + 'points of one scan circle', 'samples', 3, 10000,
         kind='integer'),
    _est('at_rest.scan.slot_harmonics', _AT_REST + 'circle harmonic of slot 0 and 1 (P1; '
         'coprime with the points, under half of them)', '-', 1, 100, kind='integer_array',
         length=2),
    _est('at_rest.scan.slot_periods', _AT_REST + 'circle periods of slot 0 and 1 (P1)', '-', 1,
         100, kind='integer_array', length=2),
    _est('at_rest.scan.radius_std_factor', _AT_REST + 'scan radius per angle std (P2)', '-'),
    _est('at_rest.scan.radius_min_rad', _AT_REST + 'smallest scan radius (P2)', 'rad',
         high=math.pi / 2, positive=True),
    _est('at_rest.scan.radius_max_rad', _AT_REST + 'largest scan radius (P2; >= '
         'at_rest.scan.radius_min_rad)', 'rad', high=math.pi / 2, positive=True),
    _est('at_rest.scan.radius_link_down_rad', _AT_REST + 'scan radius with the link down',
         'rad', high=math.pi / 2, positive=True),
    _est('at_rest.scan.lock_std_rad', _AT_REST + 'angle std under which the scan drops to '
         'at_rest.scan.radius_min_rad (P2; 0: never)', 'rad', high=math.pi / 2),
    _est('at_rest.control.max_std_rad', _AT_REST + 'the centre moves once the angle std is '
         'under this', 'rad', high=math.pi, positive=True),
    _est('scan.radius_resolution_rad', 'scan radius quantum (P2)', 'rad', high=math.pi / 2,
         positive=True),
    _est('control.gain', 'G of the centre step u = G e_hat', '-', high=1.0, positive=True),
    _est('observability_window_samples', 'samples stacked for the observability figure',
         'samples', 1, 10000, kind='integer'),
    _est('search.max_rad', 'spiral search: largest distance from its origin (P3)', 'rad',
         high=math.pi, positive=True),
    _est('search.block_samples', 'not taking turns: the two spirals advance in alternate '
         'blocks of this many samples (0: at once)', 'samples', 0, 100000, kind='integer'),
    _est('link.lost_snr', 'lost link: a sample under this many photodiode noise stds is weak',
         '-', positive=True),
    _est('link.acquire_snr', 'back to tracking at the first sample over this many noise stds '
         '(>= link.lost_snr)', '-', positive=True),
    _est('link.lost_samples', 'lost link: consecutive weak samples before the search',
         'samples', 1, 100000, kind='integer'),
    ParamSpec(ESTIMATOR_PREFIX + 'rate_bank.enabled', 'bool', _BANK + 'on (off: w_hat 0 until '
              'the LOS-rate fit has its window)'),
    _est('rate_bank.pan_rates_rad_s', _BANK + 'LOS-rate hypotheses on pan, tilt 0 (B2)',
         'rad/s', -math.pi, math.pi, kind='double_array'),
    _est('rate_bank.window_samples', _BANK + 'samples of the score (B1)', 'samples', 1, 100000,
         kind='integer'),
    _est('rate_bank.temperature', _BANK + 'tau of the weights exp(-J / (2 tau)) (B2)', '-',
         positive=True),
    _est('rate_bank.gate_nis', _BANK + "a sample's NIS counts at most this in the score (B1)",
         '-', positive=True),
)
ESTIMATOR_SCHEMA_BY_NAME: dict[str, ParamSpec] = {spec.name: spec for spec in ESTIMATOR_SCHEMA}

#: The groups of keys that are a robot's hardware: shared, or given per robot.
HARDWARE_GROUPS = ('led', 'receiver', 'frontend', 'gimbal', 'imu')


def _robot_hardware_specs(robot: str) -> tuple[ParamSpec, ...]:
    return tuple(
        replace(spec, name=f'{PREFIX}{robot}.{spec.name[len(PREFIX):]}',
                description=f'{robot} only: {spec.description} (default: {spec.name})')
        for spec in FIELD_SCHEMA if spec.name[len(PREFIX):].split('.')[0] in HARDWARE_GROUPS)


#: Optional per-robot hardware keys (``field.robot_a.led.intensity_w_per_sr``, ...): each is
#: the shared key of the same name for that robot alone (same type, unit and range).
ROBOT_HARDWARE_SCHEMA: tuple[ParamSpec, ...] = tuple(
    spec for robot in ROBOT_NAMES for spec in _robot_hardware_specs(robot))
ROBOT_HARDWARE_SCHEMA_BY_NAME: dict[str, ParamSpec] = {
    spec.name: spec for spec in ROBOT_HARDWARE_SCHEMA}


@dataclass(frozen=True)
class LedConfig:
    """LED pattern and power."""

    pattern: str
    width_rad: float
    lambertian_order: float
    intensity_w_per_sr: float


@dataclass(frozen=True)
class ReceiverConfig:
    """Receiver angular response and area."""

    pattern: str
    width_rad: float
    lambertian_order: float
    fov_rad: float
    area_m2: float


@dataclass(frozen=True)
class ImuConfig:
    """Body rate gyro."""

    gyro_noise_std_rad_per_s: float
    gyro_bias_std_rad_per_s: float


@dataclass(frozen=True)
class RobotConfig:
    """One robot: its motion and its hardware."""

    name: str
    motion: MotionConfig
    gimbal: GimbalConfig
    led: LedConfig
    receiver: ReceiverConfig
    front_end: FrontEndConfig
    imu: ImuConfig


@dataclass(frozen=True)
class ScoringConfig:
    """Definitions of the field scores (docs/field.md)."""

    error_threshold_rad: float
    acquisition_window_s: float
    divergence_rad: float
    final_fraction: float
    lock_deadline_s: float


@dataclass(frozen=True)
class FieldConfig:
    """A whole validated field scenario."""

    sample_period_s: float
    steps: int
    seed: int
    geometry_substeps: int
    message_slots: int
    water_type: str
    attenuation_per_m: float
    data_rate_bit_per_s: float
    fec_ber_limit: float
    background_power_w: float
    fading: FadingConfig
    bubbles: BubbleConfig
    robots: tuple[RobotConfig, RobotConfig]
    scoring: ScoringConfig
    #: The ``field.estimator.*`` keys given (name, value), sorted; absent ones: the agent's.
    estimator: tuple[tuple[str, Any], ...] = ()
    #: Where the keys came from (a file name), for the agents' error messages.
    source: str = ''


def validate_field_params(params: Mapping[str, Any], source: str = '') -> dict[str, Any]:
    """Validate the ``field.*`` keys of a flat mapping; every shared key must be present, the
    per-robot hardware keys (:data:`ROBOT_HARDWARE_SCHEMA`) and the estimator's
    (:data:`ESTIMATOR_SCHEMA`) are optional.

    Raises
    ------
    ValueError
        Naming the first unknown, missing or invalid key and the source.
    """
    where = f' in {source}' if source else ''
    checked: dict[str, Any] = {}
    for name, value in params.items():
        if not name.startswith(PREFIX):
            continue
        spec = FIELD_SCHEMA_BY_NAME.get(name) or ROBOT_HARDWARE_SCHEMA_BY_NAME.get(name) \
            or ESTIMATOR_SCHEMA_BY_NAME.get(name)
        if spec is None:
            close = difflib.get_close_matches(
                name, [*FIELD_SCHEMA_BY_NAME, *ROBOT_HARDWARE_SCHEMA_BY_NAME,
                       *ESTIMATOR_SCHEMA_BY_NAME], n=1)
            hint = f' (did you mean {close[0]!r}?)' if close else ''
            raise ValueError(f'unknown parameter {name!r}{where}{hint}')
        checked[name] = spec.validate(value, source)
    missing = [spec.name for spec in FIELD_SCHEMA if spec.name not in checked]
    if missing:
        raise ValueError(f'missing field parameter(s){where}: {", ".join(missing)}')
    return checked


def _motion(p: Mapping[str, Any], robot: str) -> MotionConfig:
    m = f'{PREFIX}{robot}.motion.'
    sway = SwayConfig(*(p[m + 'sway.' + key] for key in (
        'amplitude_m', 'period_s', 'ou_std_m', 'ou_time_constant_s', 'amplitude_rad',
        'ou_std_rad')))
    return MotionConfig(*(p[m + key] for key in (
        'kind', 'position_m', 'velocity_m_per_s', 'circle_centre_m', 'rate_rad_per_s',
        'period_s', 'attitude_rpy_rad', 'yaw_rate_rad_per_s', 'waypoints_csv')), sway=sway)


def _group(p: Mapping[str, Any], group: str, cls, keys: tuple[str, ...]):
    return cls(*(p[f'{PREFIX}{group}.{key}'] for key in keys))


def _robot_view(p: Mapping[str, Any], robot: str) -> tuple[dict[str, Any], dict[str, str]]:
    """The validated keys as robot ``robot`` sees them (its own hardware keys in place of the
    shared ones), and the key each hardware value came from (for the error messages)."""
    view, origin = dict(p), {}
    own = f'{PREFIX}{robot}.'
    for name, value in p.items():
        if name in ROBOT_HARDWARE_SCHEMA_BY_NAME and name.startswith(own):
            shared = PREFIX + name[len(own):]
            view[shared], origin[shared] = value, name
    return view, origin


def _robot_config(p: Mapping[str, Any], robot: str, sample_period_s: float,
                  where: str) -> RobotConfig:
    """One robot's motion and hardware, with the checks that involve several keys."""
    view, origin = _robot_view(p, robot)

    def key(name: str) -> str:
        return origin.get(PREFIX + name, PREFIX + name)

    lower, upper = view[PREFIX + 'gimbal.joint_lower_rad'], view[PREFIX + 'gimbal.joint_upper_rad']
    if any(lo >= hi for lo, hi in zip(lower, upper)):
        raise ValueError(f'{key("gimbal.joint_lower_rad")} must be below '
                         f'{key("gimbal.joint_upper_rad")}{where}')
    motion = f'{PREFIX}{robot}.motion.'
    if p[motion + 'kind'] == 'waypoints' and not p[motion + 'waypoints_csv']:
        raise ValueError(f'{motion}kind is waypoints but {motion}waypoints_csv is empty{where}')
    if p[motion + 'sway.ou_time_constant_s'] <= 0.0:
        raise ValueError(f'{motion}sway.ou_time_constant_s must be > 0{where}')
    if view[PREFIX + 'frontend.model'] == 'direct_voltage' and \
            view[PREFIX + 'frontend.bit_noise_std_v'] <= 0.0:
        raise ValueError(f'{key("frontend.bit_noise_std_v")} must be > 0 for the '
                         f'direct_voltage front end{where}')
    if view[PREFIX + 'frontend.vd_window_s'] > sample_period_s + 1e-12:
        raise ValueError(f'{key("frontend.vd_window_s")} must be <= sample_period_s{where}')
    gimbal = _group(view, 'gimbal', GimbalConfig, (
        'rate_limit_rad_per_s', 'accel_limit_rad_per_s2', 'joint_lower_rad', 'joint_upper_rad',
        'command_latency_s', 'encoder_noise_std_rad', 'encoder_resolution_rad',
        'initial_error_rad', 'initial_error_direction'))
    led = _group(view, 'led', LedConfig, ('pattern', 'width_rad', 'lambertian_order',
                                          'intensity_w_per_sr'))
    receiver = _group(view, 'receiver', ReceiverConfig, (
        'pattern', 'width_rad', 'lambertian_order', 'fov_rad', 'area_m2'))
    front_end = _group(view, 'frontend', FrontEndConfig, (
        'model', 'responsivity_a_per_w', 'transimpedance_ohm', 'post_gain', 'bandwidth_hz',
        'dark_current_a', 'amplifier_noise_a_per_sqrt_hz', 'temperature_k', 'adc_bits',
        'adc_full_scale_v', 'vd_window_s', 'vd_noise_std_v', 'bit_noise_std_v'))
    imu = _group(view, 'imu', ImuConfig, ('gyro_noise_std_rad_per_s',
                                          'gyro_bias_std_rad_per_s'))
    return RobotConfig(robot, _motion(p, robot), gimbal, led, receiver, front_end, imu)


def field_config_from_params(params: Mapping[str, Any], source: str = '') -> FieldConfig:
    """Build the :class:`FieldConfig` of a flat parameter mapping (``field.*`` validated here;
    ``sample_period_s``, ``steps`` and ``seed`` are the scenario's own)."""
    p = dict(validate_field_params(params, source))
    where = f' (in {source})' if source else ''
    for key in ('sample_period_s', 'steps', 'seed'):
        if key not in params:
            raise ValueError(f'missing parameter {key!r}{where}')
    try:
        attenuation = attenuation_coefficient_per_m(p[PREFIX + 'water.type'],
                                                    p[PREFIX + 'water.attenuation_per_m'])
    except ValueError as error:
        raise ValueError(f'field.water.type: {error}{where}') from error
    robots = tuple(_robot_config(p, name, float(params['sample_period_s']), where)
                   for name in ROBOT_NAMES)
    return FieldConfig(
        sample_period_s=float(params['sample_period_s']), steps=int(params['steps']),
        seed=int(params['seed']), geometry_substeps=p[PREFIX + 'geometry_substeps'],
        message_slots=p[PREFIX + 'messages.slots'], water_type=p[PREFIX + 'water.type'],
        attenuation_per_m=attenuation,
        data_rate_bit_per_s=p[PREFIX + 'link.data_rate_bit_per_s'],
        fec_ber_limit=p[PREFIX + 'link.fec_ber_limit'],
        background_power_w=p[PREFIX + 'ambient.background_power_w'],
        fading=_group(p, 'fading', FadingConfig, (
            'enabled', 'scintillation_index', 'coherence_time_s', 'points_per_coherence_time',
            'direction_correlation')),
        bubbles=_group(p, 'bubbles', BubbleConfig, ('enabled', 'rate_per_s', 'duration_s',
                                                     'depth_db', 'shared')),
        robots=robots,  # type: ignore[arg-type]
        scoring=_group(p, 'scoring', ScoringConfig, (
            'error_threshold_rad', 'acquisition_window_s', 'divergence_rad', 'final_fraction',
            'lock_deadline_s')),
        estimator=tuple(sorted((name, value) for name, value in p.items()
                               if name in ESTIMATOR_SCHEMA_BY_NAME)),
        source=source,
    )
