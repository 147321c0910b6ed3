"""SI units on the topics (issue 13 item 3): the one per-step ⇄ SI conversion, the contract's
pack/unpack functions, and the unit of every field in the topic table."""

from __future__ import annotations

import numpy as np
import pytest

from uwoc_ros.contract import messages as msgs
from uwoc_ros.contract import topics
from uwoc_ros.core import units
from uwoc_ros.core.sim import simulate
from uwoc_ros.params import load_scenario

DT = 0.1
#: Every unit a field may have on a topic: SI units and their products, or none.
SI_UNITS = {'V', 'rad', 'rad/s', 'rad/s²', 's', 'V²', 'rad²', 'rad²/s²', 'V·rad', 'V·rad/s',
            'rad²/s', 'step', 'SI²', ''}


def test_conversions_and_why_the_simulator_round_trips():
    x = np.random.default_rng(0).standard_normal(10_000)
    assert np.array_equal(units.to_si(x, units.PER_S, DT), x / DT)
    assert np.array_equal(units.to_si(x, units.PER_S2, DT), x / (DT * DT))
    assert units.to_si(1.5, units.SAME, DT) == 1.5
    trip = units.round_trip(x, units.PER_S2, DT)
    assert np.abs(trip - x).max() <= 4e-16 * np.abs(x).max()
    assert np.count_nonzero(trip != x) > 100        # not exact: hence the simulator's round trip
    # floats and arrays give the same bits (a node converts floats, the simulator arrays)
    assert [units.round_trip(float(v), units.PER_S2, DT) for v in x[:50]] == list(trip[:50])
    with pytest.raises(ValueError, match='unit kind'):
        units.to_si(1.0, 'per_minute', DT)


def test_every_field_has_an_si_unit_and_a_kind():
    for topic in topics.TOPICS:
        for spec in topic.field_specs:
            assert spec.unit in SI_UNITS, (topic.name, spec)
            assert spec.kind in units.KINDS, (topic.name, spec)
            assert 'rad/step' not in spec.unit, (topic.name, spec)
            assert spec.unit.endswith('/s') or spec.unit.endswith('/s²') \
                or spec.kind == units.SAME, (topic.name, spec)
        if topic.type_name == topics.JOINT_STATE:
            assert topic.fields and len(set(topic.fields)) == len(topic.fields), topic.name
    assert {s.name for s in topics.TRUTH.field_specs} == {'amplitude', 'gimbal_angle',
                                                          'gimbal_rate'}


def test_pack_writes_si_and_unpack_reads_the_paper_units():
    x = (5.0, 2.0, 0.3)
    P = np.array([[1.0, 0.1, 0.2], [0.1, 2.0, 0.3], [0.2, 0.3, 4.0]])
    estimate = msgs.pack_estimate(7, x, P, DT, 'r/gimbal')
    named = msgs.named_values(estimate)
    assert estimate.header.frame_id == 'r/gimbal'
    assert named['gimbal_rate'] == 0.3 / DT and named['gimbal_angle'] == 2.0
    assert named['var_gimbal_rate'] == 4.0 / (DT * DT)
    assert named['cov_gimbal_angle_rate'] == 0.3 / DT and named['var_amplitude'] == 1.0
    stamp, back = msgs.unpack_estimate(estimate, DT)
    assert stamp == 7 and back == (5.0, 2.0, units.round_trip(0.3, units.PER_S, DT))
    np.testing.assert_allclose(msgs.unpack_covariance(estimate, DT), P, rtol=1e-15)
    command = msgs.pack_command(7, 1.5, DT)
    assert command.accel.angular.z == 1.5 / (DT * DT)
    assert msgs.unpack_command(command, DT)[1] == units.round_trip(1.5, units.PER_S2, DT)
    sample = msgs.unpack_photodiode(msgs.pack_photodiode(7, 1.0, 0.5, 0.2, DT), DT)
    assert (sample.vd_v, sample.psi_rad) == (1.0, 0.5)
    assert sample.applied_command == units.round_trip(0.2, units.PER_S2, DT)
    entry = msgs.SetpointEntry(7, 5.0, 0.1, 0, 0, 1)
    assert msgs.unpack_setpoint(msgs.pack_setpoint(entry, DT), DT).r3_rad_per_step == \
        units.round_trip(0.1, units.PER_S, DT)
    figures = msgs.unpack_step(msgs.pack_step(topics.CONTROLLER_STEP, 7, {
        'command': 0.5, 'u_max': 1.5, 'setpoint': 2.0}, DT))
    assert figures['u_max'] == 1.5 / (DT * DT) and figures['setpoint'] == 2.0


def test_the_scorer_columns_convert_by_the_fields_kinds():
    values = np.array([[5.0, 2.0, 3.0], [5.0, 2.5, -1.0]])
    back = msgs.step_units(topics.TRUTH, topics.TRUTH.fields, values, DT)
    assert np.array_equal(back[:, :2], values[:, :2])
    assert np.array_equal(back[:, 2], values[:, 2] * DT)
    command = msgs.step_units(topics.COMMAND, (), np.array([[150.0]]), DT)
    assert command[0, 0] == 150.0 * (DT * DT)


def test_simulator_passes_what_travels_through_the_same_conversion():
    """simulate() gives the controller x̂ as the estimate topic carries it and applies u as the
    command topic carries it: a hand-written loop with the round trips equals it exactly."""
    scenario = load_scenario(overrides={'steps': 40, 'controller.name': 'lqr'})
    result = simulate(scenario)
    assert np.isfinite(result.estimate).all()
    dt = scenario.sample_period_s
    applied = units.round_trip(result.command[0], units.PER_S2, dt)
    from uwoc_ros.core.world.paper_plant import noise_table, propagate
    _, w, _ = noise_table(np.random.default_rng(scenario.seed), scenario.plant, 40)
    truth = result.truth[0, 0][None, :]
    for k in range(40):
        truth = propagate(truth, applied[k:k + 1], w[k][None, :])
        assert np.array_equal(truth[0], result.truth[0, k + 1]), k


def test_the_gimbal_is_a_joint_angle_with_its_rate_as_velocity():
    """truth, estimate, set-point: ``gimbal_angle``'s velocity is the rate (rad/s), the other
    velocities and every effort are 0 (same length as position: rosbags reads them)."""
    msg = msgs.pack_truth(7, (5.0, 2.0, 0.3), DT)
    angle = list(msg.name).index('gimbal_angle')
    assert msg.velocity[angle] == msg.position[list(msg.name).index('gimbal_rate')] == 0.3 / DT
    assert sum(abs(v) for i, v in enumerate(msg.velocity) if i != angle) == 0.0
    assert len(msg.velocity) == len(msg.effort) == len(msg.position) and not any(msg.effort)
    estimate = msgs.pack_estimate(7, (5.0, 2.0, 0.3), np.eye(3), DT)
    assert estimate.velocity[1] == 0.3 / DT
    photodiode = msgs.pack_photodiode(7, 1.0, 0.5, 0.2, DT)
    assert not any(photodiode.velocity)
