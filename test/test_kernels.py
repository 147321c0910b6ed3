"""The world's compiled loops (``core/world/kernels.py``) against the plain numpy code they
replace: the same numbers, bit for bit, on every limit, pattern and non-finite input, and the
same closed-loop records (issue 17 item 5).
"""

from pathlib import Path

import numpy as np
import pytest

from uwoc_ros.core.control.field_agents import make_field_agents
from uwoc_ros.core.control.gimbal_frames import boresight, cross_norm
from uwoc_ros.core.estimation.anchor_ekf import AnchorEkf, AnchorEkfConfig, anchor_measurement
from uwoc_ros.core.field_loop import run_field
from uwoc_ros.core.world import field, kernels
from uwoc_ros.core.world import gimbal as gimbal_module
from uwoc_ros.core.world.field_schema import field_config_from_params
from uwoc_ros.core.world.geometry import angle_between, boresight_body
from uwoc_ros.core.world.optics import relative_pattern
from uwoc_ros.params import load_params

ROOT = Path(__file__).resolve().parents[1]
TAN = ROOT / 'config' / 'tan.yaml'
FIELD = ROOT / 'config' / 'field.yaml'
#: tan.yaml at the anchor's 1.84 m point, bodies fixed to the world frame (static: shared LOS).
TAN_PROTOCOL = {'field.robot_a.motion.position_m': [1.2, 0.0, 0.0],
                'field.robot_b.motion.position_m': [-0.64, 0.0, 0.0],
                'field.robot_a.motion.attitude_rpy_rad': [0.0, 0.0, 0.0],
                'field.robot_b.motion.attitude_rpy_rad': [0.0, 0.0, 0.0]}


def _reference_servo_rate(error, rate_now, accel_max, rate_max, dt):
    """The servo's rate (kernels.servo_rate) in numpy, elementwise."""
    sign = np.where(error >= 0.0, 1.0, -1.0)
    distance = sign * error
    rate = sign * rate_now
    brake = gimbal_module.BRAKING_MARGIN * accel_max
    rest = distance - 0.5 * rate * dt
    braking = 0.5 * (-brake * dt + np.sqrt((brake * dt) ** 2
                                           + 8.0 * brake * np.maximum(rest, 0.0)))
    exact = 2.0 * distance / dt - rate
    target = np.where(rest >= 0.0, np.minimum(braking, exact), exact)
    return sign * np.minimum(target, rate_max)


def _reference_advance(gimbal, commands):
    """One sample of the gimbal in plain numpy (the code before issue 17): (2,) limits
    broadcast, a new array per operation; ``commands`` per sub-step. Returns (angles, mean
    accel, cut) and leaves the state in ``gimbal``."""
    dt = gimbal.dt
    accel_max, rate_max = gimbal.accel_max[0], gimbal.rate_max[0]
    lower, upper = gimbal.lower[0], gimbal.upper[0]
    angles = np.empty((gimbal.runs, gimbal.substeps, 2))
    accel_sum, cut = np.zeros((gimbal.runs, 2)), np.zeros(gimbal.runs)
    for q, command in enumerate(commands):
        if gimbal.mode == 'position':
            error = command - gimbal.angle
            deadbeat = error / (dt * dt) - 1.5 * gimbal.rate / dt
            second = error / (dt * dt) - 0.5 * gimbal.rate / dt
            feasible = (np.abs(deadbeat) <= accel_max) & (np.abs(second) <= accel_max)
            far = ~feasible
            limits = [np.broadcast_to(x, error.shape)[far] for x in (accel_max, rate_max)]
            deadbeat[far] = (_reference_servo_rate(error[far], gimbal.rate[far], *limits,
                                                  dt) - gimbal.rate[far]) / dt
            wanted = deadbeat
        else:
            wanted = command
        accel = np.clip(wanted, -accel_max, accel_max)
        unlimited = gimbal.rate + accel * dt
        over_rate = np.abs(unlimited) > rate_max
        rate = np.clip(unlimited, -rate_max, rate_max)
        angle = gimbal.angle + 0.5 * (gimbal.rate + rate) * dt
        limited = (angle < lower) | (angle > upper)
        angle = np.clip(angle, lower, upper)
        rate[limited] = 0.0
        applied = (rate - gimbal.rate) / dt
        tolerance = 1e-9 * (np.abs(wanted) + 1.0)
        if gimbal.mode == 'position':
            off = (np.abs(accel - wanted) > tolerance) | limited | over_rate
        else:
            off = np.abs(applied - wanted) > tolerance
        cut += off.any(axis=1)
        accel_sum += applied
        gimbal.angle, gimbal.rate = angle, rate
        angles[:, q] = angle
    gimbal._step += 1
    return angles, accel_sum / gimbal.substeps, cut


def _reference_step(gimbal):
    """Gimbal.advance through :func:`_reference_advance` (the commands in force per sub-step)."""
    first = gimbal._step * gimbal.substeps
    return _reference_advance(gimbal, [gimbal._command_at(first + q)
                                       for q in range(gimbal.substeps)])


@pytest.mark.parametrize('seed, runs', [(2, 64), (7, 96)])
@pytest.mark.parametrize('mode', ['position', 'acceleration'])
@pytest.mark.parametrize('latency_s', [0.0, 0.07])
def test_gimbal_loop_equals_numpy_with_limits_and_non_finite_commands(mode, latency_s, seed,
                                                                      runs):
    """The compiled sample against the plain numpy loop on twin gimbals: angles, mean
    acceleration, cut counts and the state equal every sample, with the acceleration, rate
    and joint limits binding somewhere, the deadbeat law everywhere in some samples, signed
    zeros, and NaN and ±inf commands in a few runs (carried as numpy's NaN-propagating
    minimum and maximum carry them)."""
    config = gimbal_module.GimbalConfig(
        rate_limit_rad_per_s=(1.0, 0.5), accel_limit_rad_per_s2=(8.0, 3.0),
        joint_lower_rad=(-1.0, -0.3), joint_upper_rad=(1.0, 0.4), command_latency_s=latency_s,
        encoder_noise_std_rad=0.0, encoder_resolution_rad=0.0, initial_error_rad=0.0,
        initial_error_direction='pan')
    rng = np.random.default_rng(seed)
    substeps = 10
    compiled, plain = (gimbal_module.Gimbal(config, runs, 0.5, substeps, mode)
                       for _ in range(2))
    start = rng.uniform(-0.3, 0.3, size=(runs, 2))
    compiled.reset(start)
    plain.reset(start)
    scale = 1.2 if mode == 'position' else 12.0
    cut_total = 0.0
    for sample in range(15):
        command = rng.normal(scale=scale, size=(runs, 2))
        if sample % 3 == 2:   # near the current angles: the deadbeat law everywhere
            command = compiled.angle + rng.normal(scale=1e-4, size=(runs, 2)) \
                if mode == 'position' else np.zeros((runs, 2))
        if sample in (4, 9):
            command[:3] = [[np.nan, 0.1], [np.inf, -np.inf], [0.0, np.nan]]
        if sample == 6:
            command[5:8] = [[0.0, -0.0], [-0.0, 0.0], [1e300, -1e300]]
        compiled.command(command)
        plain.command(command)
        got, expected = compiled.advance(), _reference_step(plain)
        for a, b in zip(got, expected):
            assert np.array_equal(a, b, equal_nan=True), sample
        assert np.array_equal(compiled.angle, plain.angle, equal_nan=True)
        assert np.array_equal(compiled.rate, plain.rate, equal_nan=True)
        cut_total += got[2].sum()
    assert cut_total > 0, 'no limit was hit: the test would not test the limits'


def _numpy_patterns(angles, los, led, receiver):
    psi = angle_between(boresight_body(angles), los)
    return psi, relative_pattern(psi, *led), relative_pattern(psi, *receiver)


@pytest.mark.parametrize('led, receiver', [
    (('gaussian', 0.19, 1.0, np.pi / 2), ('gaussian', 0.26, 1.0, 0.52)),
    (('lambertian', 0.19, 1.0, np.pi / 2), ('lambertian', 0.26, 2.0, 0.52)),
    (('lambertian', 0.19, 0.5, np.pi / 2), ('lambertian', 0.26, 1.7, 0.52)),
    (('gaussian', 0.19, 1.0, np.pi / 2), ('cosine_fov', 0.26, 1.0, 0.52))])
@pytest.mark.parametrize('shared', [True, False])
def test_node_patterns_equal_numpy(led, receiver, shared):
    """ψ and both patterns at every node: the compiled loop against boresight_body,
    angle_between and relative_pattern, on angles with repeated nodes (reused where the
    LOS is shared), signed zeros (different bits: not reused), NaN, and ψ beyond π/2 and
    beyond the field of view."""
    rng = np.random.default_rng(3)
    runs, nodes = 200, 6
    angles = rng.uniform(-np.pi, np.pi, size=(runs, nodes, 2))
    angles[::2, 2:] = angles[::2, 1:2]                  # at rest from node 1
    angles[1, :, 0] = [0.0, -0.0, 0.0, 0.0, -0.0, -0.0]
    angles[3, 2] = np.nan
    angles[5, 3:, 1] = np.nan
    los_rows = rng.normal(size=(runs, 3))
    los_rows /= np.linalg.norm(los_rows, axis=1, keepdims=True)
    los = np.broadcast_to(los_rows[:, None], (runs, nodes, 3)) if shared else \
        los_rows[:, None] + 0.01 * rng.normal(size=(runs, nodes, 3))
    codes = [(kernels.PATTERN_CODES[p[0]], *p[1:]) for p in (led, receiver)]
    out = [np.empty((runs, nodes)) for _ in range(3)]
    kernels.node_patterns(angles, los, shared, codes[0], codes[1], *out)
    expected = _numpy_patterns(angles, los, (led[0], led[1], led[2], led[3]),
                               (receiver[0], receiver[1], receiver[2], receiver[3]))
    for got, want in zip(out, expected):
        assert np.array_equal(got, want, equal_nan=True)
    psi = expected[0]
    assert np.any(psi > np.pi / 2) and np.any(psi < 0.5), 'ψ does not cover the patterns'


def _config(path, overrides):
    return field_config_from_params(load_params([path], overrides), str(path))


@pytest.mark.parametrize('path, overrides, name', [
    (TAN, TAN_PROTOCOL, 'anchor'), (TAN, TAN_PROTOCOL, 'scanning'), (FIELD, {}, 'oracle'),
    (FIELD, {'field.led.pattern': 'lambertian', 'field.led.lambertian_order': 2.0,
             'field.receiver.pattern': 'cosine_fov'}, 'oracle')])
def test_world_records_equal_with_the_numpy_paths(monkeypatch, path, overrides, name):
    """Whole closed-loop runs with the compiled gimbal and node patterns and with the numpy
    code in their place: every recorded array bit-identical (static and moving robots)."""
    config = _config(path, overrides)
    runs, steps = (0, 3, 8, 21), 30

    def run():
        record = run_field(config, make_field_agents(name, config), runs, steps=steps)
        return {k: v for k, v in vars(record).items() if isinstance(v, np.ndarray)}

    compiled = run()

    def plain_node_gains(world, angles, los_body):
        """ψ and the patterns at every node in numpy (no reuse)."""
        psi_end, led, rx = [], [], []
        for i, robot in enumerate(world.config.robots):
            psi = angle_between(boresight_body(angles[i]), los_body[i])
            psi_end.append(psi[:, -1])
            led.append(world._pattern(robot.led, psi))
            rx.append(world._pattern(robot.receiver, psi))
        return psi_end, world._link_gains(led, rx, world._path_gain())

    monkeypatch.setattr(gimbal_module.Gimbal, 'advance', _reference_step)
    monkeypatch.setattr(field.FieldWorld, '_node_gains', plain_node_gains)
    reference = run()
    assert compiled.keys() == reference.keys()
    for key in compiled:
        assert np.array_equal(compiled[key], reference[key], equal_nan=True), key


def test_unknown_pattern_is_named():
    from types import SimpleNamespace

    with pytest.raises(ValueError, match="unknown angular pattern 'bessel'"):
        field._pattern_args(SimpleNamespace(pattern='bessel', width_rad=0.1,
                                            lambertian_order=1.0))


def _reference_anchor_measurement(state: np.ndarray, offset_rad: np.ndarray,
                             receiver_width_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """anchor_ekf.anchor_measurement (E2)-(E4) in numpy passes (the code before issue 17's
    compiled model)."""
    f1 = boresight(offset_rad)
    pan = state[:, 1]
    tilt = state[:, 2]
    cp, sp, ct, st = np.cos(pan), np.sin(pan), np.cos(tilt), np.sin(tilt)
    f2 = np.stack((ct * cp, ct * sp, st), axis=-1)
    cos_psi = np.einsum('ri,ri->r', f1, f2)
    sin_psi = cross_norm(f1, f2)
    psi = np.arctan2(sin_psi, cos_psi)
    g = np.exp(-(psi / receiver_width_rad) ** 2)
    # dX/dx2 = f1 . db/dpan, dX/dx3 = f1 . db/dtilt
    dx_dpan = ct * (f1[:, 1] * cp - f1[:, 0] * sp)
    dx_dtilt = f1[:, 2] * ct - st * (f1[:, 0] * cp + f1[:, 1] * sp)
    at_peak = sin_psi <= 0.0
    # x1 g'(psi) dpsi/dX = x1 (-2 psi g / w^2) (-1 / sin psi)
    with np.errstate(divide='ignore', invalid='ignore'):
        factor = np.where(at_peak, 0.0,
                          state[:, 0] * 2.0 * psi * g / (receiver_width_rad ** 2 * sin_psi))
    jacobian = np.stack((g, factor * dx_dpan, factor * dx_dtilt), axis=-1)
    return state[:, 0] * g, jacobian


def test_anchor_measurement_equals_numpy():
    """The anchor EKF's compiled model against numpy: random states and offsets, the peak
    (ψ = 0: the Jacobian's angle entries 0), non-finite states, a non-contiguous view."""
    rng = np.random.default_rng(9)
    runs = 500
    state = np.column_stack((rng.uniform(0.0, 2.0, runs), rng.normal(scale=0.3, size=(runs, 2))))
    offset = rng.normal(scale=0.05, size=(runs, 2))
    state[:5, 1:], offset[:5] = 0.0, 0.0                   # on the peak
    state[5:8, 1:] = offset[5:8]                           # scan offset on the LOS estimate
    state[8, 1], state[9, 0], offset[10, 1] = np.nan, np.inf, np.nan
    for width in (np.radians(15.0), 0.26):
        got = anchor_measurement(state, offset, width)
        want = _reference_anchor_measurement(state, offset, width)
        for a, b in zip(got, want):
            assert np.array_equal(a, b, equal_nan=True)
    wide = np.column_stack((state, state))[:, :3]          # a strided view
    for a, b in zip(anchor_measurement(wide, offset[::1], 0.26),
                    _reference_anchor_measurement(wide, offset, 0.26)):
        assert np.array_equal(a, b, equal_nan=True)
    assert np.all(anchor_measurement(state, offset, 0.26)[1][:5, 1:] == 0.0)


def _reference_full_update(ekf, y_v, offset_rad, applied_rad, valid=None):
    """AnchorEkf.full_update (E1)-(E6) in numpy (the code before issue 17's compiled
    filter); updates ``ekf.x`` and ``ekf.P``."""
    x_prior = ekf.x.copy()
    x_prior[:, 1:] -= applied_rad
    y_hat, C = _reference_anchor_measurement(x_prior, offset_rad, ekf.config.receiver_width_rad)
    P_prior = ekf.P.copy()
    for i in range(3):
        P_prior[:, i, i] += ekf._q[i]
    PCt = np.einsum('rij,rj->ri', P_prior, C)
    CP = np.einsum('ri,rij->rj', C, P_prior)
    S = np.einsum('ri,ri->r', C, PCt) + ekf.config.measurement_noise_var_v2
    K = PCt / S[:, None]
    innovation = y_v - y_hat
    if valid is not None:
        K *= valid[:, None]
        innovation = np.where(valid, innovation, 0.0)
    ekf.x = x_prior + K * innovation[:, None]
    np.maximum(ekf.x[:, 0], 0.0, out=ekf.x[:, 0])
    ekf.P = P_prior - K[:, :, None] * CP[:, None, :]
    return y_hat, innovation


@pytest.mark.parametrize('runs', [1, 7, 300])
def test_anchor_full_update_equals_numpy(runs):
    """The compiled full update against numpy over 40 updates of twin filters: x, P, the
    predicted voltage and the innovation equal, with rejected samples (valid False), a NaN
    sample, the gain clamped at 0 and centre rotations applied."""
    rng = np.random.default_rng(runs)
    compiled, plain = AnchorEkf(AnchorEkfConfig()), AnchorEkf(AnchorEkfConfig())
    compiled.reset(runs)
    plain.reset(runs)
    truth = rng.normal(scale=0.1, size=(runs, 2))
    for k in range(40):
        offset = rng.normal(scale=0.04, size=(runs, 2))
        applied = rng.normal(scale=0.01, size=(runs, 2)) if k % 2 else np.zeros((runs, 2))
        y = np.exp(-np.sum((truth - offset) ** 2, axis=1) / 0.26 ** 2) \
            + rng.normal(scale=0.05, size=runs)
        if k % 5 == 3:
            y = -np.abs(y) * 20.0                           # drives the gain below 0: clamped
        valid = None if k % 3 else rng.random(runs) > 0.3
        if k == 7:
            y[0] = np.nan
            valid = np.isfinite(y)
        got = compiled.full_update(y, offset, applied, valid)
        want = _reference_full_update(plain, y, offset, applied, valid)
        for a, b in zip(got, want):
            assert np.array_equal(a, b, equal_nan=True), k
        assert np.array_equal(compiled.x, plain.x, equal_nan=True), k
        assert np.array_equal(compiled.P, plain.P, equal_nan=True), k
    assert np.any(compiled.x[:, 0] == 0.0) or runs == 1
