"""Core model: config, link budget, plant, scan and noise (no ROS graph)."""

import math
from pathlib import Path

import numpy as np
import pytest

from uwoc_ros.core.schema import SCENARIO_SCHEMA, scenario_from_params
from uwoc_ros.core.world import link, water
from uwoc_ros.core.world import paper_plant as plant
from uwoc_ros.params import default_params_path, load_scenario, read_params_file

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def scenario():
    return load_scenario()


def test_paper_yaml_is_table_one(scenario):
    assert scenario.plant.initial_state == (5.0, 2.0, 3.0)
    assert scenario.estimator.initial_estimate == (5.0, 2.0, 3.0)
    assert scenario.estimator.initial_covariance_diag == (1000.0,) * 3
    assert scenario.estimator.process_noise_cov_diag == (0.0025,) * 3
    assert scenario.estimator.measurement_noise_cov_diag == (100.0, 100.0)
    assert scenario.plant.measurement_noise_std == pytest.approx(math.sqrt(0.001))
    assert scenario.controller.lqr.q_diag == (30.0, 1.0) and scenario.controller.lqr.r == 1000
    assert scenario.controller.pid.ki == (0.2, 0.5)
    assert scenario.sample_period_s == 0.1 and scenario.steps == 1200
    assert len(scenario.scan.offsets) == 20 and scenario.scan.unit == 'rad'


def test_every_schema_key_is_in_paper_yaml():
    params = read_params_file(default_params_path())
    assert {spec.name for spec in SCENARIO_SCHEMA} <= set(params)


def test_unknown_key_names_key_and_file(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    plant:\n      initial_stat: [1.0, 2.0, 3.0]\n')
    with pytest.raises(ValueError, match=r'plant.initial_stat.*bad.yaml'):
        load_scenario([bad])


@pytest.mark.parametrize('key, value, message', [
    ('controller.u_max', -1.0, 'must be >'),
    ('controller.u_max', 0.0, 'must be >'),
    ('controller.name', 'foo', 'not one of'),
    ('plant.initial_state', [1.0, 2.0], 'expected 3 elements'),
    ('estimator.initial_covariance_diag', [1.0, -1.0, 1.0], 'must be >'),
    ('steps', 0, 'must be >='),
    ('sample_period_s', float('nan'), 'finite'),
    ('controller.clip_to_u_max', 'yes', 'true or false'),
    ('scan.unit', 'grad', 'not one of'),
])
def test_bad_values_rejected_with_reason(key, value, message, tmp_path):
    with pytest.raises(ValueError, match=message) as info:
        load_scenario(overrides={key: value})
    assert key in str(info.value)


def test_node_parameters_in_a_scenario_file_are_known(tmp_path):
    """A file written for the graph (scenario and node keys) also serves the simulator."""
    both = tmp_path / 'both.yaml'
    both.write_text('/**:\n  ros__parameters:\n    steps: 50\n    command_timeout_s: 1.0\n')
    assert load_scenario([both]).steps == 50


def test_bad_params_file_names_the_file(tmp_path):
    bad = tmp_path / 'broken.yaml'
    bad.write_text('/**: [1, 2\n')
    with pytest.raises(ValueError, match='broken.yaml'):
        load_scenario([bad])


def test_setpoint_schedule_validated(scenario):
    changed = scenario.with_overrides(**{'setpoint.steps': [0, 600],
                                         'setpoint.values_rad': [0.0, 5.0]})
    assert changed.setpoint.value_at(599) == 0.0 and changed.setpoint.value_at(600) == 5.0
    assert changed.setpoint.change_steps() == (600,)
    with pytest.raises(ValueError, match='same length'):
        scenario.with_overrides(**{'setpoint.steps': [0, 600]})
    with pytest.raises(ValueError, match='start at 0'):
        scenario.with_overrides(**{'setpoint.steps': [5], 'setpoint.values_rad': [1.0]})


def test_beer_lambert_and_voltage(scenario):
    c = link.attenuation_per_m(scenario.link)
    assert c == water.WATER_TYPES['clear_ocean']
    assert link.beer_lambert_transmittance(c, 5.0) == pytest.approx(math.exp(-0.755))
    # eq. 11 with the default link budget gives the paper's x1 = 5 V on axis
    assert link.voltage_scale_v(scenario.link) == pytest.approx(5.0, rel=1e-6)
    # cos φ dependence (eq. 10-11) and the Gaussian Iθ profile
    assert link.photodiode_voltage_v(scenario.link, 0.0, math.pi / 3) == pytest.approx(2.5,
                                                                                     rel=1e-6)
    sigma = scenario.link.beam_std_rad
    assert link.angular_intensity_w_per_sr(sigma, 1.0, sigma) == pytest.approx(math.exp(-0.5))
    assert water.WATER_TYPES['turbid_harbor'] > water.WATER_TYPES['coastal_ocean'] > c


def test_vmin_direction_and_ber(scenario):
    vmin = link.minimum_voltage_v(scenario.link)
    assert vmin == pytest.approx(1.0, rel=1e-6)
    # Pe(Vmin) = ε0, and a larger voltage gives a smaller error (NOTES item 1: Vd ≥ Vmin)
    assert link.ook_bit_error_probability(vmin, scenario.link) == pytest.approx(1e-6, rel=1e-6)
    assert link.ook_bit_error_probability(1.2 * vmin, scenario.link) < 1e-6
    assert link.ook_bit_error_probability(0.8 * vmin, scenario.link) > 1e-6
    assert link.ook_bit_error_probability(-1.0, scenario.link) == pytest.approx(0.5)
    assert link.ber_angle_bound_rad(5.0, vmin) == pytest.approx(math.acos(0.2))
    assert math.isinf(link.ber_angle_bound_rad(5.0, 0.0))
    assert math.isnan(link.ber_angle_bound_rad(0.5, vmin))
    with pytest.raises(ValueError):
        link.q_function_inverse(0.0)


def test_plant_step_is_eq18():
    x = np.array([[5.0, 2.0, 3.0]])
    nxt = plant.propagate(x, np.array([-1.5]), np.array([[0.1, 0.2, 0.3]]))
    np.testing.assert_allclose(nxt, [[5.1, 5.2, 1.8]])
    assert plant.measure(x, -2.0)[0] == pytest.approx(5.0)


def test_scan_units(scenario):
    rad = plant.scan_offsets_rad(scenario.scan)
    assert rad[0] == -2.0 and plant.scan_offset_rad(rad, 20) == -2.0
    deg = scenario.with_overrides(**{'scan.unit': 'deg'})
    assert plant.scan_offsets_rad(deg.scan)[4] == pytest.approx(-math.radians(10.0))


def test_noise_table_equals_sequential_draws(scenario):
    v0, w, v = plant.noise_table(np.random.default_rng(7), scenario.plant, 50)
    rng = np.random.default_rng(7)
    assert plant.initial_noise(rng, scenario.plant) == v0
    for k in range(50):
        wk, vk = plant.step_noise(rng, scenario.plant)
        np.testing.assert_array_equal(wk, w[k])
        assert vk == v[k]


def test_scenario_round_trip(scenario):
    again = scenario_from_params(scenario.params)
    assert again == scenario


def test_config_dir_override(tmp_path, monkeypatch):
    """``UWOC_CONFIG_DIR`` replaces the packaged config (ament index, else the source tree);
    a directory without paper.yaml is named in the error."""
    from uwoc_ros.params import CONFIG_DIR_ENV, config_dir

    text = (config_dir() / 'paper.yaml').read_text().replace('steps: 1200', 'steps: 77')
    (tmp_path / 'paper.yaml').write_text(text)
    monkeypatch.setenv(CONFIG_DIR_ENV, str(tmp_path))
    assert config_dir() == tmp_path and load_scenario().steps == 77
    monkeypatch.setenv(CONFIG_DIR_ENV, str(tmp_path / 'nowhere'))
    with pytest.raises(ValueError, match='UWOC_CONFIG_DIR=.*nowhere'):
        load_scenario()


@pytest.mark.parametrize('text, message', [
    ('steps: 5\n', 'not a ROS 2 params file'),
    ('', 'not a ROS 2 params file'),
    ('controler:\n  ros__parameters:\n    controller: pid\n',
     "section 'controler' names no node.*did you mean 'controller'"),
    ('/**/controler:\n  ros__parameters:\n    controller: pid\n',
     "section '/\\*\\*/controler' names no node"),
    ('/**:\n  ros__parameters:\n    controler: pid\n',
     "unknown parameter 'controler'.*did you mean 'controller'"),
    ('/**:\n  ros__parameters: {}\n/**/channel:\n  ros__parameters:\n    comand_timeout_s: 1\n',
     "unknown parameter 'comand_timeout_s'.*did you mean 'command_timeout_s'"),
])
def test_params_file_sections_and_keys_checked_everywhere(tmp_path, text, message):
    """Every section names a node, every key of every section is in the whole schema."""
    from uwoc_ros.params import read_params_file

    bad = tmp_path / 'typo.yaml'
    bad.write_text(text)
    for read in (lambda: read_params_file(bad), lambda: read_params_file(bad, '/pair1/estimator'),
                 lambda: load_scenario([bad])):
        with pytest.raises(ValueError, match=message) as info:
            read()
        assert 'typo.yaml' in str(info.value) and '\n' not in str(info.value)


def test_node_sections_of_a_params_file_are_accepted(tmp_path):
    from uwoc_ros.params import read_params_file

    good = tmp_path / 'good.yaml'
    good.write_text('/**:\n  ros__parameters:\n    steps: 50\n/pair1/channel:\n'
                    '  ros__parameters:\n    command_timeout_s: 1.0e-1\n'
                    '/**/estimator:\n  ros__parameters:\n'
                    '    validation:\n      vd_max_v: 1e2\n')
    assert read_params_file(good, '/pair1/channel') == {'steps': 50, 'command_timeout_s': 0.1}
    assert read_params_file(good, '/pair2/estimator')['validation.vd_max_v'] == 100.0


def test_override_errors_name_the_override_not_paper_yaml():
    with pytest.raises(ValueError, match=r"in --set steps='abc'") as info:
        load_scenario(overrides={'steps': 'abc'}, overrides_source='--set')
    assert 'paper.yaml' not in str(info.value)
    with pytest.raises(ValueError, match='in override'):
        load_scenario(overrides={'controller.u_max': -1.0})


def test_given_parameters_are_the_final_values_in_order(tmp_path):
    """Files and ``-p`` in their order, the later winning; a ``-p`` value of another type
    than the file's is kept as given (rcl would keep the file's) and checked by its spec."""
    from uwoc_ros.params import default_params_path
    from uwoc_ros.params.ros_args import check_given, given_parameters

    paper = str(default_params_path())
    given = given_parameters(['node', '--ros-args', '-r', '__ns:=/a', '--params-file', paper,
                              '-p', 'steps:=abc', '-p', 'sample_period_s:=1e-3', '--',
                              '-p', 'seed:=5'], '/a/channel')
    assert given['steps'] == ('abc', '-p steps:=abc')
    assert given['sample_period_s'] == (0.001, '-p sample_period_s:=1e-3')
    assert given['seed'] == (0, paper)                  # after `--`: not a ROS argument
    with pytest.raises(ValueError, match=r"'steps' \(in -p steps:=abc\): expected a number"):
        check_given(given)
    later = given_parameters(['--ros-args', '-p', 'steps:=7', '--params-file', paper])
    assert later['steps'] == (1200, paper)
    assert check_given(given_parameters(['--ros-args', '--params-file', paper,
                                         '-p', 'steps:=20.0']))['steps'] == 20
    with pytest.raises(ValueError, match="'controler' \\(in -p controler:=pid\\).*controller"):
        check_given(given_parameters(['--ros-args', '-p', 'controler:=pid']))


def test_given_parameters_take_the_sections_rcl_applies(tmp_path):
    """Sections as rcl matches them: ``/**/channel`` under any namespace, a plain ``channel:``
    only in the root namespace, ``*`` one token; in the file's order."""
    from uwoc_ros.params.ros_args import given_parameters, section_matches

    path = tmp_path / 'sections.yaml'
    path.write_text('/**:\n  ros__parameters:\n    steps: 10\n'
                    'channel:\n  ros__parameters:\n    seed: 4\n'
                    '/**/channel:\n  ros__parameters:\n    steps: 20\n'
                    '/pair1/*:\n  ros__parameters:\n    command_timeout_s: 3.0\n')
    argv = ['--ros-args', '--params-file', str(path)]
    namespaced = {name: value for name, (value, _) in
                  given_parameters(argv, '/pair1/channel').items()}
    assert namespaced == {'steps': 20, 'command_timeout_s': 3.0}
    root = {name: value for name, (value, _) in given_parameters(argv, '/channel').items()}
    assert root == {'steps': 20, 'seed': 4}
    assert given_parameters(argv, '/pair2/estimator') == {'steps': (10, str(path))}
    assert not section_matches('/*/channel', '/a/b/channel')
    node_only = ['--ros-args', '-p', 'channel:steps:=3', '-p', '/**/estimator:steps:=4']
    assert given_parameters(node_only, '/channel') == {'steps': (3, '-p channel:steps:=3')}
    assert given_parameters(node_only, '/a/estimator')['steps'][0] == 4
