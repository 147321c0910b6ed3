"""The field world: two robots, two gimbals, the water channel and the photodiodes, batched.

One :class:`FieldWorld` owns the world state and every random stream of R runs. Each sample k
covers the window (t_{k−1}, t_k] (the first one, k = 0, is a window before the start in which
everything holds still). Per window:

1. each gimbal integrates its command over Q sub-steps (:mod:`.gimbal`);
2. both robots' poses are evaluated at the Q sub-step ends (:mod:`.trajectories`);
3. the LOS, the distance and each robot's pointing error ψ give, per direction, the on-level
   received power at the Q + 1 nodes t_{k−1}, …, t_k (:mod:`.optics`);
4. on M ≥ Q channel sub-steps (as fine as the fading needs) the power is interpolated
   linearly between the nodes and multiplied by the fade and by the bubbles (:mod:`.fading`);
5. the receiving robot's front end gives the instantaneous BER per sub-step, its window
   average (the BER the bits see), the counted bit errors, and Vd: the mean over the last
   ``vd_window_s`` of the window (the whole window in ``field.yaml``) (:mod:`.photodiode`);
6. a message sent in the window arrives if the window's counted BER is under the FEC limit;
7. the encoders and the gyro are read at t_k.

Direction 0 is A→B (A's LED, B's photodiode), direction 1 is B→A.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
from scipy.special import ndtr

from uwoc_ros.core.world import streams
from uwoc_ros.core.world.fading import (
    Ar1Block,
    BubbleEvents,
    ar1_coefficient,
    covered_fraction,
    fading_substeps,
    log_intensity_std,
)
from uwoc_ros.core.world.field_schema import FieldConfig, RobotConfig
from uwoc_ros.core.world.geometry import (
    angle_between,
    azimuth_elevation,
    boresight_body,
    line_of_sight,
    rotation_from_rpy,
    rotation_vector,
    world_to_body,
    wrap_angle_rad,
)
from uwoc_ros.core.world.gimbal import Gimbal
from uwoc_ros.core.world.node_reuse import shared_along_nodes
from uwoc_ros.core.world.optics import path_gain_per_m2, relative_pattern
from uwoc_ros.core.world.photodiode import (
    BerTable,
    adc,
    binomial_from_uniform,
    bits_per_sample,
    ook_ber,
    q_factor,
    snr_db,
    vd_noise_std_v,
    vd_signal_v,
)
from uwoc_ros.core.world.robot_io import RobotAction, RobotObservation, RobotTruth
from uwoc_ros.core.world.trajectories import Trajectory

DIRECTIONS = ('a_to_b', 'b_to_a')
#: How the world evaluates the BER of every channel sub-step: ``table`` (:class:`BerTable`,
#: relative error < 1e-5, the default) or ``exact`` (erfc per sub-step, the reference).
BER_METHODS = ('table', 'exact')


@dataclass
class LinkSample:
    """One direction's figures of the latest sample, arrays over R runs."""

    bits: int
    bit_errors: np.ndarray
    window_ber: np.ndarray
    delivered: np.ndarray
    mean_power_w: np.ndarray
    snr_db: np.ndarray
    vd_saturated: np.ndarray


@dataclass
class GimbalSample:
    """What one gimbal did over the latest sample."""

    mean_accel_rad_per_s2: np.ndarray
    limited_substeps: np.ndarray


def interpolation_matrix(nodes: int, substeps: int) -> np.ndarray:
    """W (M, Q+1): linear interpolation from Q+1 equally spaced nodes on [0, 1] to the
    midpoints of M equal sub-steps (rows sum to 1)."""
    mid = (np.arange(substeps) + 0.5) / substeps * (nodes - 1)
    left = np.minimum(np.floor(mid).astype(int), nodes - 2)
    frac = mid - left
    weights = np.zeros((substeps, nodes))
    weights[np.arange(substeps), left] = 1.0 - frac
    weights[np.arange(substeps), left + 1] = frac
    return weights


def _segment_weights(weights_t: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """W^T (Q+1, M) as (left, right) weights of shape (Q, M/Q) when sub-step m lies in
    segment m // (M/Q) and mixes only that segment's two nodes (None otherwise)."""
    nodes, substeps = weights_t.shape
    segments = nodes - 1
    if substeps % segments:
        return None
    per_segment = substeps // segments
    segment = np.arange(substeps) // per_segment
    columns = np.arange(substeps)
    outside = weights_t.copy()
    outside[segment, columns] = 0.0
    outside[segment + 1, columns] = 0.0
    if np.any(outside != 0.0):
        return None
    return (weights_t[segment, columns].reshape(segments, per_segment),
            weights_t[segment + 1, columns].reshape(segments, per_segment))


def _pattern_args(part) -> tuple[int, float, float, float]:
    """(code, width, Lambertian order, field of view) of an LED or receiver for
    :func:`.kernels.node_patterns` (an LED has no field of view: π/2, as ``_pattern``)."""
    from uwoc_ros.core.world.kernels import PATTERN_CODES

    if part.pattern not in PATTERN_CODES:
        raise ValueError(f'unknown angular pattern {part.pattern!r}; known: '
                         f'{", ".join(PATTERN_CODES)}')
    return (PATTERN_CODES[part.pattern], float(part.width_rad), float(part.lambertian_order),
            float(getattr(part, 'fov_rad', math.pi / 2)))


class FieldWorld:
    """Two robots in the water, R runs at once.

    Parameters
    ----------
    config : FieldConfig
    run_indices : sequence of int, optional
        Global run indices (default 0 … R−1 with R = ``runs``); run r always draws the same
        random numbers, whichever other runs are in the batch.
    runs : int, optional
        R when ``run_indices`` is not given (default 1).
    command_modes : (str, str)
        Each robot's gimbal command mode (its agent's ``command_mode``).
    waypoints : (ndarray or None, ndarray or None)
        Waypoint tables of the robots whose motion is ``waypoints`` (read by the caller).
    initial_gimbal_rad : (ndarray or None, ndarray or None)
        Start gimbal angles (R, 2) of a robot, instead of its ``initial_error_rad`` (a
        protocol's own draws, e.g. the anchor's published start offsets).
    start_positions_m : (ndarray or None, ndarray or None)
        Start positions (R, 3) of a robot whose motion is ``static``, instead of its
        ``position_m`` (the points of a distance sweep batched as runs of one world; both
        robots must then be static).
    horizon_steps : int, optional
        Steps the runs may last (default ``config.steps``; a guard only: nothing is drawn
        up to it, so an open-ended world, e.g. a real-time node, may pass a huge one).
    block_steps : int
        Steps of random draws (normals, bubble events) drawn at once (does not change any
        result).
    ber_method : str
        One of :data:`BER_METHODS`.
    """

    def __init__(self, config: FieldConfig, run_indices: Sequence[int] | None = None,
                 runs: int = 1, command_modes: Sequence[str] = ('acceleration',) * 2,
                 waypoints: Sequence[np.ndarray | None] = (None, None),
                 initial_gimbal_rad: Sequence[np.ndarray | None] = (None, None),
                 horizon_steps: int | None = None,
                 start_positions_m: Sequence[np.ndarray | None] = (None, None),
                 block_steps: int = streams.DEFAULT_BLOCK_STEPS,
                 ber_method: str = 'table') -> None:
        if ber_method not in BER_METHODS:
            raise ValueError(f'ber_method must be one of {BER_METHODS}, got {ber_method!r}')
        self.config = config
        self.run_indices = np.asarray(range(runs) if run_indices is None else run_indices,
                                      dtype=int)
        self.runs = len(self.run_indices)
        self.command_modes = tuple(command_modes)
        self.waypoints = tuple(waypoints)
        self.initial_gimbal_rad = tuple(initial_gimbal_rad)
        for index, angles in enumerate(self.initial_gimbal_rad):
            if angles is not None and np.shape(angles) != (self.runs, 2):
                raise ValueError(f'{config.robots[index].name}: initial_gimbal_rad must have '
                                 f'shape ({self.runs}, 2), got {np.shape(angles)}')
        self.start_positions_m = tuple(start_positions_m)
        if any(p is not None for p in self.start_positions_m) and any(
                robot.motion.kind != 'static' for robot in config.robots):
            raise ValueError('start_positions_m: both robots must have static motion')
        self.block_steps = block_steps
        self.horizon_steps = config.steps if horizon_steps is None else int(horizon_steps)
        self.dt_s = config.sample_period_s / config.geometry_substeps
        self.channel_substeps = fading_substeps(config.fading, config.sample_period_s,
                                                config.geometry_substeps)
        self.bits = bits_per_sample(config.data_rate_bit_per_s, config.sample_period_s)
        sub_step = config.sample_period_s / self.channel_substeps
        self.vd_substeps = [min(self.channel_substeps, max(1, int(round(
            robot.front_end.vd_window_s / sub_step)))) for robot in config.robots]
        self._weights_t = interpolation_matrix(config.geometry_substeps + 1,
                                               self.channel_substeps).T.copy()
        self._segment_weights = _segment_weights(self._weights_t)
        self.step_index = 0
        self.ber_method = ber_method
        tables: dict = {}  # one table per distinct front end (both robots share one)
        self._ber_tables = [tables.setdefault(robot.front_end, BerTable(
            robot.front_end, robot.front_end.responsivity_a_per_w * config.background_power_w))
            for robot in config.robots]
        self._pattern_args = [(_pattern_args(robot.led), _pattern_args(robot.receiver))
                              for robot in config.robots]
        # scratch (R, M) buffers of one direction's channel, reused every sample
        shape = (self.runs, self.channel_substeps)
        self._power = [np.empty(shape), np.empty(shape)]
        self._work = np.empty(shape)
        self._current = np.empty(shape)
        self._index = np.empty(shape, dtype=np.intp)

    # ------------------------------------------------------------------ set-up
    def _stream(self, key: Sequence[int], width: int) -> streams.NormalStream:
        return streams.NormalStream(self.config.seed, self.run_indices, key, width,
                                    self.block_steps)

    def reset(self) -> tuple[RobotObservation, RobotObservation]:
        """Start the R runs at t = 0; returns both robots' observations of sample 0."""
        cfg, runs = self.config, self.runs
        q_nodes, m_sub = cfg.geometry_substeps, self.channel_substeps
        self.step_index = 0
        initial = [self._stream((robot, streams.INITIAL), 0) for robot in (0, 1)]
        starts = [np.asarray(robot.motion.position_m, dtype=float) for robot in cfg.robots]
        draws = [stream.initial((6 + 6 + 3 + 1 + 1,)) for stream in initial]
        self.trajectories = []
        for index, robot in enumerate(cfg.robots):
            phases = 2.0 * math.pi * ndtr(draws[index][:, :6])
            self.trajectories.append(Trajectory(robot.motion, starts[1 - index], phases,
                                                draws[index][:, 6:12],
                                                self.waypoints[index],
                                                self.start_positions_m[index]))
        self.gyro_bias = [draws[i][:, 12:15] * cfg.robots[i].imu.gyro_bias_std_rad_per_s
                          for i in (0, 1)]
        self.motion_streams = [self._stream((i, streams.MOTION),
                                            q_nodes * self.trajectories[i].ou_draws_per_node)
                               for i in (0, 1)]
        self.sensor_streams = [self._stream((i, streams.SENSORS), 5) for i in (0, 1)]
        self.receiver_streams = [self._stream((i, streams.RECEIVER),
                                              (m_sub if cfg.fading.enabled else 0) + 2)
                                 for i in (0, 1)]
        self._reset_fading()
        self._reset_bubbles()
        poses = [traj.poses(np.zeros(1), self._motion_normals(i, 1))
                 for i, traj in enumerate(self.trajectories)]
        self._position = [pose[0][:, -1] for pose in poses]
        self._rotation = [rotation_from_rpy(pose[1][0, -1]) if traj.constant_attitude
                          else rotation_from_rpy(pose[1][:, -1])
                          for pose, traj in zip(poses, self.trajectories)]
        los_body = self._los_body(self._position, self._rotation)
        self.gimbals = []
        for i, robot in enumerate(cfg.robots):
            gimbal = Gimbal(robot.gimbal, runs, cfg.sample_period_s, q_nodes,
                            self.command_modes[i])
            start = self.initial_gimbal_rad[i]
            gimbal.reset(self._initial_angles(robot, los_body[i], draws[i][:, 15])
                         if start is None else np.asarray(start, dtype=float))
            self.gimbals.append(gimbal)
        self._scan = [np.zeros((runs, 2)), np.zeros((runs, 2))]
        self._messages = [np.zeros((runs, cfg.message_slots)) for _ in (0, 1)]
        self._sent = False
        psi = [angle_between(boresight_body(self.gimbals[i].angle), los_body[i])
               for i in (0, 1)]
        gains = self._gains(psi, self._distance)
        self._last_gains = gains
        self._last_azel = [azimuth_elevation(los_body[i]) for i in (0, 1)]
        self._azel_memo: list[tuple[np.ndarray, np.ndarray] | None] = [None, None]
        nodes = [np.repeat(g[:, None], q_nodes + 1, axis=1) for g in gains]
        self.gimbal_samples = [GimbalSample(np.zeros((runs, 2)), np.zeros(runs))
                               for _ in (0, 1)]
        return self._finish(nodes, psi, los_body, self._last_azel,
                            [np.zeros((runs, 3)), np.zeros((runs, 3))], -1, self._last_azel)

    def _motion_normals(self, robot: int, nodes: int) -> np.ndarray | None:
        if not self.trajectories[robot].ou_draws_per_node:
            return None
        if nodes == 1:  # the start pose: the OU's stationary start, no innovation
            return np.zeros((self.runs, 6))
        return self.motion_streams[robot].next()

    def _initial_angles(self, robot: RobotConfig, los_body: np.ndarray, draw: np.ndarray
                        ) -> np.ndarray:
        """Gimbal angles whose boresight is exactly ``initial_error_rad`` off the LOS."""
        azel = azimuth_elevation(los_body)
        delta = robot.gimbal.initial_error_rad
        direction = {'pan': np.zeros(self.runs), 'tilt': np.full(self.runs, math.pi / 2),
                     'random': 2.0 * math.pi * ndtr(draw)}[robot.gimbal.initial_error_direction]
        az, el = azel[:, 0], azel[:, 1]
        e_az = np.stack((-np.sin(az), np.cos(az), np.zeros(self.runs)), axis=-1)
        e_el = np.stack((-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)),
                        axis=-1)
        tangent = np.cos(direction)[:, None] * e_az + np.sin(direction)[:, None] * e_el
        return azimuth_elevation(math.cos(delta) * los_body + math.sin(delta) * tangent)

    def _reset_fading(self) -> None:
        cfg = self.config
        self._fade_state = [np.zeros(self.runs), np.zeros(self.runs)]
        if not cfg.fading.enabled:
            return
        self._fade_sigma = log_intensity_std(cfg.fading.scintillation_index)
        rho = ar1_coefficient(cfg.sample_period_s / self.channel_substeps,
                              cfg.fading.coherence_time_s)
        self._ar1 = Ar1Block(self.channel_substeps, rho, self._fade_sigma)
        z0 = [self.receiver_streams[1 - d].initial((1,))[:, 0] for d in (0, 1)]
        self._fade_state = self._mix(z0[0], z0[1], self._fade_sigma)

    def _mix(self, own_ab, own_ba, scale: float):
        """Correlate the two directions: A→B uses B's draws, B→A mixes in A's."""
        rho = self.config.fading.direction_correlation
        return [scale * own_ab, scale * (rho * own_ab + math.sqrt(1.0 - rho * rho) * own_ba)]

    def _reset_bubbles(self) -> None:
        cfg = self.config
        # drawn lazily, a block of samples ahead at a time (fading.BubbleEvents): the events
        # of a run do not depend on the horizon, the block or the batch
        self._bubbles: list[BubbleEvents | None] = [None, None]
        if not cfg.bubbles.enabled or cfg.bubbles.rate_per_s <= 0.0:
            return
        keys = [(streams.SHARED, streams.BUBBLES)] if cfg.bubbles.shared else \
            [(1, streams.BUBBLES), (0, streams.BUBBLES)]
        for direction, key in enumerate(keys):
            self._bubbles[direction] = BubbleEvents(
                streams.run_generators(cfg.seed, self.run_indices, key),
                cfg.bubbles.rate_per_s, cfg.bubbles.duration_s,
                self.block_steps * cfg.sample_period_s)
        if cfg.bubbles.shared:
            self._bubbles[1] = self._bubbles[0]

    # ------------------------------------------------------------------ one sample
    def _los_body(self, position, rotation):
        # The same poses in every run, or at every node (read-only broadcast views: no per-run
        # sway, static robots): computed on one row of that axis and broadcast back (the same
        # numbers, elementwise; test_batch_throughput).
        shape = np.shape(position[0])
        shared = [axis for axis in range(len(shape) - 1)
                  if shape[axis] > 1 and all(np.ndim(r) == 2 for r in rotation)
                  and all(np.ndim(p) == len(shape) and p.strides[axis] == 0 for p in position)]
        if shared:
            cut = tuple(slice(0, 1) if axis in shared else slice(None)
                        for axis in range(len(shape) - 1))
            position = [p[cut] for p in position]
        unit, distance = line_of_sight(position[0], position[1])
        los = [world_to_body(rotation[0], unit), world_to_body(rotation[1], -unit)]
        if shared:
            distance = np.broadcast_to(distance, shape[:-1])
            los = [np.broadcast_to(v, shape) for v in los]
        self._distance = distance
        return los

    def _gains(self, psi, distance) -> list[np.ndarray]:
        """On-level received power per direction (W) for pointing errors ψ_A, ψ_B."""
        robots = self.config.robots
        return self._link_gains([self._pattern(robot.led, psi[i]) for i, robot in
                                 enumerate(robots)],
                                [self._pattern(robot.receiver, psi[i]) for i, robot in
                                 enumerate(robots)],
                                path_gain_per_m2(distance, self.config.attenuation_per_m))

    def _link_gains(self, led, rx, path) -> list[np.ndarray]:
        """On-level received power per direction (W) from each robot's LED and receiver
        pattern gains and the path gain."""
        robots = self.config.robots
        return [robots[0].led.intensity_w_per_sr * led[0] * robots[1].receiver.area_m2 * rx[1]
                * path,
                robots[1].led.intensity_w_per_sr * led[1] * robots[0].receiver.area_m2 * rx[0]
                * path]

    def _node_gains(self, angles, los_body):
        """ψ at the last node and the on-level power per direction at the Q nodes.

        ψ and the patterns by the compiled loop (:func:`.kernels.node_patterns`): where the
        LOS is the same at every node (static robots), computed only at the nodes where the
        gimbal angle changed and copied forward (:mod:`.node_reuse`: the same numbers); the
        path gain once per run where the distance is the same at every node.
        """
        from uwoc_ros.core.world.kernels import node_patterns

        psi_end, led, rx = [], [], []
        shape = angles[0].shape[:2]
        for i, (led_args, rx_args) in enumerate(self._pattern_args):
            psi, led_i, rx_i = np.empty(shape), np.empty(shape), np.empty(shape)
            node_patterns(angles[i], los_body[i], shared_along_nodes(los_body[i]), led_args,
                          rx_args, psi, led_i, rx_i)
            psi_end.append(psi[:, -1].copy())
            led.append(led_i)
            rx.append(rx_i)
        return psi_end, self._link_gains(led, rx, self._path_gain())

    def _path_gain(self) -> np.ndarray:
        distance = self._distance
        attenuation = self.config.attenuation_per_m
        return np.broadcast_to(path_gain_per_m2(distance[:, :1], attenuation), distance.shape) \
            if shared_along_nodes(distance) else path_gain_per_m2(distance, attenuation)

    @staticmethod
    def _pattern(part, psi):
        return relative_pattern(psi, part.pattern, part.width_rad, part.lambertian_order,
                                getattr(part, 'fov_rad', math.pi / 2))

    def step(self, actions: Sequence[RobotAction]) -> tuple[RobotObservation, RobotObservation]:
        """Apply both robots' actions over the next window; their observations at its end."""
        cfg = self.config
        if self.step_index >= self.horizon_steps:
            raise ValueError(f'the field world was built for {self.horizon_steps} steps '
                             f'(horizon_steps)')
        q_nodes = cfg.geometry_substeps
        if len(actions) != 2:
            raise ValueError(f'the field world needs one action per robot, got {len(actions)}')
        checked = []
        for i, action in enumerate(actions):  # check both before changing anything
            name = cfg.robots[i].name
            arrays = [np.asarray(getattr(action, key), dtype=float)
                      for key in ('gimbal_command', 'tx_message', 'scan_offset_rad')]
            if arrays[1].shape == (self.runs, 0):  # an agent that sends nothing
                arrays[1] = np.zeros((self.runs, cfg.message_slots))
            for key, array, shape in zip(('gimbal_command', 'tx_message', 'scan_offset_rad'),
                                         arrays, ((self.runs, 2), (self.runs, cfg.message_slots),
                                                  (self.runs, 2))):
                if array.shape != shape:
                    raise ValueError(f'{name}: {key} must have shape {shape} (R runs'
                                     f'{", field.messages.slots" if key == "tx_message" else ""}'
                                     f'), got {array.shape}')
            checked.append(arrays)
        for i, (command, message, scan) in enumerate(checked):
            self.gimbals[i].command(command)
            self._scan[i], self._messages[i] = scan, message
        self._sent = True
        window_start = self.step_index
        times = (window_start + np.arange(1, q_nodes + 1) / q_nodes) * cfg.sample_period_s
        angles = []
        for i, gimbal in enumerate(self.gimbals):
            node_angles, mean_accel, limited = gimbal.advance()
            angles.append(node_angles)
            self.gimbal_samples[i] = GimbalSample(mean_accel, limited)
        positions, rotations, body_rate = [], [], []
        for i, traj in enumerate(self.trajectories):
            position, rpy = traj.poses(times, self._motion_normals(i, q_nodes))
            positions.append(position)
            if traj.constant_attitude:
                rotations.append(self._rotation[i])
                body_rate.append(np.zeros((self.runs, 3)))
                continue
            rotation = rotation_from_rpy(rpy)
            rotations.append(rotation)
            body_rate.append(rotation_vector(np.einsum(
                'rji,rjk->rik', self._rotation[i], rotation[:, -1])) / cfg.sample_period_s)
            self._rotation[i] = rotation[:, -1]
        los_body = self._los_body(positions, rotations)
        psi_end, gains = self._node_gains(angles, los_body)
        nodes = [np.concatenate((self._last_gains[d][:, None], gains[d]), axis=1)
                 for d in (0, 1)]
        self._last_gains = [g[:, -1] for g in gains]
        azel_end = [self._los_azimuth_elevation(i, los_body[i][:, -1]) for i in (0, 1)]
        # the same LOS at the last two nodes (a broadcast view): the same azimuth/elevation
        azel_before = [self._last_azel[i] if q_nodes == 1 else azel_end[i]
                       if shared_along_nodes(los_body[i]) else
                       azimuth_elevation(los_body[i][:, -2]) for i in (0, 1)]
        self._last_azel = azel_end
        self._distance = self._distance[:, -1]
        self.step_index += 1
        return self._finish(nodes, psi_end, [lb[:, -1] for lb in los_body], azel_before,
                            body_rate, window_start, azel_end)

    def _los_azimuth_elevation(self, robot: int, los: np.ndarray) -> np.ndarray:
        """``azimuth_elevation(los)`` (R, 2) of robot ``robot``'s LOS at the end of the sample,
        kept with the LOS's bits: a static pair's LOS is the same, bit for bit, at every
        sample, and the same bits give the same angles (a copy is returned)."""
        bits = np.ascontiguousarray(los).view(np.int64)
        memo = self._azel_memo[robot]
        if memo is not None and memo[0].shape == bits.shape and np.array_equal(memo[0], bits):
            return memo[1].copy()
        azel = azimuth_elevation(los)
        self._azel_memo[robot] = (bits.copy(), azel.copy())
        return azel

    def _channel(self, direction: int, nodes: np.ndarray, window_start: int):
        """Per-sub-step on-level power of one direction through fading and bubbles."""
        cfg = self.config
        m_sub = self.channel_substeps
        # Σ_q nodes[:, q] W[q, :] elementwise, not a BLAS product: a BLAS kernel may round
        # differently for another batch size, and a run must not depend on the batch
        weights = self._weights_t
        power, work = self._power[direction], self._work
        if self._segment_weights is not None:
            # each sub-step mixes its segment's two nodes only: the same products and sums
            # as the loop below without its exact zeros (bit-identical, 3 passes, not 2Q + 1)
            left, right = self._segment_weights
            shape = (self.runs, *left.shape)
            np.multiply(nodes[:, :-1, None], left, out=power.reshape(shape))
            power += np.multiply(nodes[:, 1:, None], right, out=work.reshape(shape)).reshape(
                power.shape)
        else:
            np.multiply(nodes[:, :1], weights[0], out=power)
            for q in range(1, weights.shape[0]):
                power += np.multiply(nodes[:, q:q + 1], weights[q], out=work)
        receiver = 1 - direction  # A→B is received by B
        draws = self._draws[receiver]
        if cfg.fading.enabled:
            if direction == 0:
                innovations = draws[:, :m_sub]
            else:
                rho = cfg.fading.direction_correlation
                innovations = draws[:, :m_sub] if rho == 0.0 else (
                    math.sqrt(1.0 - rho * rho) * draws[:, :m_sub]
                    + rho * self._draws[1][:, :m_sub])
            log_fade = self._ar1(innovations, self._fade_state[direction], out=work)
            self._fade_state[direction] = log_fade[:, -1].copy()
            log_fade -= 0.5 * self._fade_sigma ** 2
            power *= np.exp(log_fade, out=log_fade)
        events = self._bubbles[direction]
        if events is not None:
            start_s = window_start * cfg.sample_period_s
            end_s = start_s + cfg.sample_period_s
            table = events.window(start_s, end_s)
            hit = np.any((table < end_s) & (table + cfg.bubbles.duration_s > start_s), axis=1)
            if np.any(hit):
                edges = np.linspace(start_s, end_s, m_sub + 1)
                cover = covered_fraction(table[hit], cfg.bubbles.duration_s, edges)
                power[hit] *= 1.0 - (1.0 - cfg.bubbles.transmission) * cover
        return power

    def _finish(self, nodes, psi_end, los_end, azel_before, body_rate, window_start, azel_end):
        cfg = self.config
        m_sub = self.channel_substeps
        self._draws = [stream.next() for stream in self.receiver_streams]
        self.links: list[LinkSample] = []
        vd = [None, None]
        for direction in (0, 1):
            receiver = cfg.robots[1 - direction]
            front_end = receiver.front_end
            background_a = front_end.responsivity_a_per_w * cfg.background_power_w
            power = self._channel(direction, nodes[direction], window_start)
            on_current = np.multiply(power, front_end.responsivity_a_per_w, out=self._current)
            if self.ber_method == 'table':
                window_ber = self._ber_tables[1 - direction].window_mean(
                    on_current, self._work, self._index)
            else:
                window_ber = ook_ber(q_factor(front_end, on_current, background_a)).mean(axis=1)
            mean_on = on_current.mean(axis=1)
            n_vd = self.vd_substeps[1 - direction]
            vd_on = mean_on if n_vd == m_sub else on_current[:, -n_vd:].mean(axis=1)
            draws = self._draws[1 - direction]
            extra = m_sub if cfg.fading.enabled else 0
            noisy = (vd_signal_v(front_end, vd_on, background_a)
                     + vd_noise_std_v(front_end, vd_on, background_a,
                                      n_vd * cfg.sample_period_s / m_sub) * draws[:, extra])
            vd[1 - direction], saturated = adc(front_end, noisy)
            errors = binomial_from_uniform(ndtr(draws[:, extra + 1]), self.bits, window_ber)
            delivered = errors < cfg.fec_ber_limit * self.bits
            self.links.append(LinkSample(
                self.bits, errors, window_ber, delivered, power.mean(axis=1),
                snr_db(q_factor(front_end, mean_on, background_a)), saturated))
        observations, truths = [], []
        for i in (0, 1):
            sensors = self.sensor_streams[i].next()
            gimbal = self.gimbals[i]
            imu = cfg.robots[i].imu
            gyro = body_rate[i] + self.gyro_bias[i] + imu.gyro_noise_std_rad_per_s \
                * sensors[:, 2:5]
            incoming = self.links[1 - i]
            valid = incoming.delivered & self._sent
            message = np.where(valid[:, None], self._messages[1 - i], 0.0)
            observations.append(RobotObservation(
                step=self.step_index, time_s=self.step_index * cfg.sample_period_s,
                vd_v=vd[i], encoder_rad=gimbal.encoder(sensors[:, :2]), gyro_rad_per_s=gyro,
                rx_message=message, rx_valid=valid))
            azel = azel_end[i]
            centre = angle_between(boresight_body(gimbal.angle - self._scan[i]), los_end[i])
            truths.append(RobotTruth(
                pointing_error_rad=psi_end[i], scan_centre_error_rad=centre,
                los_az_el_rad=azel,
                los_az_el_rate_rad_per_s=wrap_angle_rad(azel - azel_before[i]) / self.dt_s,
                gimbal_angle_rad=gimbal.angle.copy(), gimbal_rate_rad_per_s=gimbal.rate.copy(),
                distance_m=np.asarray(self._distance).reshape(self.runs).copy()))
        self.truths = tuple(truths)
        return observations[0], observations[1]
