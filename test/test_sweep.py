"""uwoc_sweep (issue 16 item 3): the grid, its tables, serial = processes = Dask, progress,
errors. Small grids of a few short runs: the figures are the sweep's, not the tests'."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from uwoc_ros.analysis import sweep
from uwoc_ros.analysis.sweep_grid import GridPoint, load_grid, pan_range_exceeded, point_overrides
from uwoc_ros.core.control.agent_pairs import (
    AGENT_PAIRS,
    agent_pair_names,
    make_agent_pair,
)
from uwoc_ros.core.field_loop import run_field
from uwoc_ros.params import load_params

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
RUNS, STEPS = 3, 12


def write_grid(tmp_path: Path, text: str) -> Path:
    path = tmp_path / 'grid.yaml'
    path.write_text(text.replace('CONFIG', str(CONFIG)))
    return path


SMALL_GRID = """
protocols:
  field:
    params: CONFIG/field.yaml
    distance_m: [2.0, 5.0]
    los_rate_deg_s: [0.0, 20.0]
    fading: ['off', 0.1]
  tan:
    params: CONFIG/tan.yaml
    distance_m: [2.3]
    speed_m_per_s: [0.0, 0.02]
    water: [custom]
    set: {field.messages.slots: 5}
"""


def small_plan(tmp_path: Path, runs: int = RUNS, only=('field', 'tan')) -> sweep.SweepPlan:
    protocols = load_grid(write_grid(tmp_path, SMALL_GRID), only)
    return sweep.plan_sweep(protocols, None, runs, STEPS, {})


def test_the_default_grid_is_valid_and_every_registered_pair_is_placed():
    protocols = load_grid(CONFIG / 'sweep.yaml')
    assert [p.name for p in protocols] == ['field', 'field_fast', 'field_sinusoid',
                                           'field_margin', 'tan', 'tan_speed']
    plan = sweep.plan_sweep(protocols, None, 1, None, {})
    assert plan.applied['field'] == ['oracle', 'frozen', 'anchor', 'extremum_seeking',
                                     'scanning_mpc', 'scanning_lqr', 'scanning_pid', 'scanning_p']
    assert set(plan.skipped['field']) == {'scanning'}
    assert plan.applied['tan'] == plan.applied['tan_speed'] == list(agent_pair_names())
    speed = [t for t in plan.tasks if t.point.protocol == 'tan_speed']
    assert {t.steps for t in speed} == {200}
    assert all(t.scenario_overrides['field.gimbal.initial_error_rad']
               == pytest.approx(math.radians(8.0)) for t in speed)
    for name in agent_pair_names():           # every pair applies somewhere
        assert any(name in agents for agents in plan.applied.values())
    assert len(plan.tasks) == sum(len(p.points()) * len(plan.applied[p.name])
                                  for p in protocols)
    assert not any(task.pan_range_exceeded for task in plan.tasks)    # the grid is designed so
    assert {t.steps for t in plan.tasks if t.point.protocol == 'field_fast'} == {60}


def test_a_point_beyond_the_pan_range_is_flagged(tmp_path):
    """10 °/s for 60 s is 600° of LOS travel: beyond the ±360° pan, flagged in the table."""
    params = load_params([CONFIG / 'field.yaml'])
    fast = GridPoint('field', 0, 5.0, 10.0, 0.0, 'los_turn', 'clear_ocean', None, 0.0)
    assert pan_range_exceeded(fast, params, 600)
    assert not pan_range_exceeded(fast, params, 60)
    swing = GridPoint('field', 0, 5.0, 10.0, 0.0, 'los_sinusoid:8', 'clear_ocean', None, 0.0)
    assert not pan_range_exceeded(swing, params, 600)              # swings by 12.7°
    grid = write_grid(tmp_path, 'protocols: {f: {params: CONFIG/field.yaml, distance_m: [5], '
                      'los_rate_deg_s: [10], fading: [off]}}')
    plan = sweep.plan_sweep(load_grid(grid), ['frozen'], 1, 600, {})
    assert plan.tasks[0].pan_range_exceeded
    result = sweep.TaskResult(plan.tasks[0].point, 'frozen', {'pan_range_exceeded': 1,
                                                             'availability_both': 0.0})
    assert '10.000!' in sweep.format_sweep_table(plan, [result])
    assert 'cable wrap' in sweep.format_link_loss(sweep.link_loss_rates([result]), 0.5)


def test_a_grid_point_sets_distance_rate_water_fading_and_margin():
    params = load_params([CONFIG / 'field.yaml'])
    point = GridPoint('field', 0, 3.0, 10.0, math.radians(10.0) * 3.0, 'los_turn',
                      'coastal_ocean', 0.2,
                      3.0)
    over = point_overrides(point, params)
    assert over['field.robot_b.motion.position_m'] == pytest.approx([3.0, 0.0, 0.0])
    assert over['field.robot_b.motion.kind'] == 'los_turn'
    assert over['field.robot_b.motion.rate_rad_per_s'] == pytest.approx(math.radians(10.0))
    assert over['field.water.type'] == 'coastal_ocean'
    assert over['field.fading.enabled'] is True
    assert over['field.fading.scintillation_index'] == 0.2
    assert over['field.led.intensity_w_per_sr'] == pytest.approx(
        params['field.led.intensity_w_per_sr'] * 10 ** 0.3)
    off = point_overrides(GridPoint('field', 0, 3.0, 0.0, 0.0, 'los_turn', 'clear_ocean', None,
                                    0.0),
                          params)
    assert off['field.fading.enabled'] is False
    swing = point_overrides(GridPoint('field', 0, 5.0, 5.0, 0.0, 'los_sinusoid:8', 'clear_ocean',
                                      None, 0.0), params)
    assert swing['field.robot_b.motion.kind'] == 'los_sinusoid'
    assert swing['field.robot_b.motion.period_s'] == 8.0
    assert swing['field.robot_b.motion.rate_rad_per_s'] == pytest.approx(math.radians(5.0))


def test_speed_axis_is_converted_to_the_los_rate(tmp_path):
    tan = load_grid(write_grid(tmp_path, SMALL_GRID), ['tan'])[0]
    fast = tan.points()[1]
    assert fast.speed_m_per_s == 0.02
    assert fast.los_rate_deg_s == pytest.approx(math.degrees(0.02 / 2.3))


def test_the_world_of_a_grid_point_turns_the_los_at_the_rate(tmp_path):
    """The scenario a point builds really has the distance and the LOS rate asked for."""
    field = load_grid(write_grid(tmp_path, SMALL_GRID), ['field'])[0]
    point = [p for p in field.points() if p.distance_m == 2.0 and p.los_rate_deg_s == 20.0][0]
    params = sweep.scenario_params(str(field.params_path), {}, point)
    config, waypoints = sweep.load_field_config(params, [field.params_path])
    from uwoc_ros.core.world.field import FieldWorld

    agents = make_agent_pair('frozen', config)
    for agent in agents:
        agent.reset(1)
    world = FieldWorld(config, [0], command_modes=['acceleration'] * 2, horizon_steps=5)
    observations = world.reset()
    for _ in range(2):                             # sample 0 holds still
        observations = world.step([a.step(o) for a, o in zip(agents, observations)])
    truth = world.truths[0]
    assert truth.distance_m == pytest.approx(2.0)
    assert np.linalg.norm(truth.los_az_el_rate_rad_per_s) == pytest.approx(
        math.radians(20.0), rel=1e-6)


def test_every_pair_of_a_point_runs_on_the_same_draws(tmp_path):
    """The sweep's tasks for two agents of one point build identical worlds: the frozen
    robots' record equals a run of the same runs by hand, and the oracle's received power
    at sample 0 (before any command acts) equals the frozen one's."""
    plan = small_plan(tmp_path, only=('field',))
    tasks = [t for t in plan.tasks if t.point.index == 3]        # 2 m, 20 °/s, fading 0.1
    assert {'oracle', 'frozen'} <= {t.agent for t in tasks}
    tasks = [t for t in tasks if t.agent in ('oracle', 'frozen')]
    records = {}
    for task in tasks:
        params = sweep.scenario_params(task.params_path, {}, task.point)
        config, waypoints = sweep.load_field_config(params, [task.params_path])
        records[task.agent] = run_field(config, make_agent_pair(task.agent, config),
                                        range(task.runs), steps=task.steps)
    assert np.array_equal(records['oracle'].mean_power_w[0], records['frozen'].mean_power_w[0])
    frozen = [r for r in sweep.execute(tasks) if r.agent == 'frozen'][0]
    from uwoc_ros.core.field_scoring import score_field

    assert frozen.scores == {**score_field(records['frozen'], config.scoring),
                             'pan_range_exceeded': 0}


def test_table_columns_csv_json_and_png(tmp_path):
    plan = small_plan(tmp_path)
    results = sweep.execute(plan.tasks)
    out = tmp_path / 'out'
    paths = sweep.write_outputs(out, plan, results, {'runs': RUNS}, 0.5)
    assert [p.name for p in paths] == ['sweep.csv', 'sweep.json', 'sweep.png']
    with open(out / 'sweep.csv') as handle:
        rows = list(csv.DictReader(handle))
    on_field = [a for a in AGENT_PAIRS if a != 'scanning']
    assert len(rows) == len(plan.tasks) == 8 * len(on_field) + 2 * len(AGENT_PAIRS)
    for column in ('protocol', 'distance_m', 'los_rate_deg_s', 'speed_m_per_s', 'motion', 'water',
                   'fading', 'led_margin_db', 'agent', 'runs', 'error_a_mean_deg',
                   'error_a_p95_deg', 'availability_both', 'availability_both_after_lock',
                   'outage_both_longest_s', 'ber_a_to_b_after_lock', 'locked_fraction'):
        assert column in rows[0], column
    assert {row['agent'] for row in rows if row['protocol'] == 'tan'} == set(AGENT_PAIRS)
    assert {row['fading'] for row in rows if row['protocol'] == 'field'} == {'off', '0.1'}
    assert all(int(float(row['runs'])) == RUNS for row in rows)
    document = json.loads((out / 'sweep.json').read_text())
    assert document['grid']['field']['skipped_agents'].keys() == {'scanning'}
    assert len(document['rows']) == len(rows)
    losses = document['link_loss']
    frozen = [x for x in losses if x['agent'] == 'frozen' and x['protocol'] == 'field'
              and x['distance_m'] == 5.0]       # 10° start errors at 5 m: never delivers
    assert len(frozen) == 2 and all(x['lost_at_los_rate_deg_s'] == 0.0 for x in frozen)
    assert (out / 'sweep.png').stat().st_size > 10_000
    text = sweep.format_sweep_table(plan, results)
    assert 'protocol field' in text and 'protocol tan' in text
    assert 'not run on field: scanning' in text
    assert len([line for line in text.splitlines() if line.startswith('  5.00')]) == 4
    assert {row['motion'] for row in rows} == {'los_turn'}


def test_a_pair_that_needs_other_message_slots_is_skipped_with_the_reason(tmp_path):
    grid = write_grid(tmp_path, 'protocols: {t: {params: CONFIG/tan.yaml, distance_m: [2.3], '
                      'speed_m_per_s: [0], water: [custom], set: {field.messages.slots: 4}}}')
    plan = sweep.plan_sweep(load_grid(grid), None, 1, 2, {})
    assert 'field.messages.slots = 4' in plan.skipped['t']['scanning']
    assert 'anchor' in plan.applied['t']


def test_link_loss_is_the_first_rate_under_the_threshold():
    def result(rate, availability):
        point = GridPoint('p', 0, 5.0, rate, 0.0, 'los_turn', 'clear_ocean', None, 0.0)
        return sweep.TaskResult(point, 'x', {'availability_both': availability})

    losses = sweep.link_loss_rates([result(10.0, 0.2), result(0.0, 0.99), result(5.0, 0.7),
                                    result(20.0, 0.9)], below=0.5)
    assert losses[0]['lost_at_los_rate_deg_s'] == 10.0
    assert losses[0]['held_up_to_los_rate_deg_s'] == 5.0
    held = sweep.link_loss_rates([result(0.0, 0.99), result(5.0, 0.7)], below=0.5)
    assert held[0]['lost_at_los_rate_deg_s'] is None
    assert held[0]['swept_up_to_los_rate_deg_s'] == 5.0


def _scores(results):
    """Comparable tuples (NaN as a string: NaN != NaN, but an identical figure)."""
    return [(r.point, r.agent, {k: 'nan' if isinstance(v, float) and math.isnan(v) else v
                                for k, v in r.scores.items()}) for r in results]


def test_serial_processes_and_dask_give_identical_results(tmp_path):
    """The same tasks, run in this process, in 2 spawned processes and on a Dask
    LocalCluster (2 worker processes), give bit-identical scores, in task order."""
    from dask.distributed import Client, LocalCluster

    plan = small_plan(tmp_path, runs=2, only=('field',))
    # scanning_mpc included: its plan no longer depends on the BLAS thread count
    # (test_mpc_determinism)
    tasks = [t for t in plan.tasks if t.point.fading is not None
             and t.agent in ('oracle', 'scanning_mpc', 'scanning_lqr')][:4]
    assert 'scanning_mpc' in {t.agent for t in tasks}
    serial = _scores(sweep.execute(tasks, jobs=1))
    parallel = _scores(sweep.execute(tasks, jobs=2))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        on_dask = _scores(sweep.execute(tasks, scheduler=client))
        by_address = _scores(sweep.execute(tasks[:1], scheduler=cluster.scheduler_address))
    assert serial == parallel == on_dask
    assert by_address == serial[:1]
    assert [s[2]['runs'] for s in serial] == [2] * len(tasks)


def test_a_point_two_protocols_share_runs_once_with_the_same_figures(tmp_path, monkeypatch):
    """``field_margin``'s +0 dB point is the ``field`` point 5 m, 5 °/s, σ_I² 0.1: the sweep
    runs it once and gives both rows the figures of the task run on its own; every task's
    row keeps its own grid point, in task order."""
    grid = write_grid(tmp_path, 'protocols: {a: {params: CONFIG/field.yaml, distance_m: [5], '
                      'los_rate_deg_s: [5], fading: [0.1]}, b: {params: CONFIG/field.yaml, '
                      'distance_m: [5], los_rate_deg_s: [5], fading: [0.1], '
                      'led_margin_db: [0, 1]}}')
    plan = sweep.plan_sweep(load_grid(grid), ['oracle', 'frozen'], 2, STEPS, {})
    assert len(plan.tasks) == 6
    calls = []
    run_task = sweep.run_task
    monkeypatch.setattr(sweep, 'run_task', lambda task: calls.append(task) or run_task(task))
    results = sweep.execute(plan.tasks, jobs=1)
    assert len(calls) == 4                       # b's +0 dB point is a's point
    assert [(r.point, r.agent) for r in results] == [(t.point, t.agent) for t in plan.tasks]
    alone = _scores([run_task(t) for t in plan.tasks])
    assert _scores(results) == alone
    assert sweep.cost_hint(plan.tasks[0]) > 0


def test_progress_bar_reports_every_task():
    stream = io.StringIO()
    bar = sweep.SweepProgress(3, stream=stream)
    point = GridPoint('field', 1, 5.0, 5.0, 0.0, 'los_turn', 'clear_ocean', None, 0.0)
    bar(0, None)
    bar(3, sweep.TaskResult(point, 'oracle', {}))
    text = stream.getvalue()
    assert '0/3 tasks' in text and '3/3 tasks' in text and '100%' in text
    assert '(last: field #1 oracle)' in text and text.endswith('\n')


def test_the_command_line_prints_the_tables_and_the_progress(tmp_path):
    grid = write_grid(tmp_path, SMALL_GRID)
    out = tmp_path / 'cli'
    proc = subprocess.run(
        [sys.executable, '-m', 'uwoc_ros.analysis.sweep', '--grid', str(grid), '--protocol',
         'tan', '--runs', '2', '--steps', '6', '--jobs', '1', '--out', str(out)],
        capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr
    tasks = 2 * len(AGENT_PAIRS)                                           # 2 points
    assert f'0/{tasks} tasks' in proc.stderr and f'100% {tasks}/{tasks} tasks' in proc.stderr
    assert 'protocol tan (tan.yaml)' in proc.stdout
    assert 'LOS rate at which the link is first lost' in proc.stdout
    assert 'load average' in proc.stdout
    assert (out / 'sweep.csv').is_file() and (out / 'sweep.json').is_file()


@pytest.mark.parametrize('grid, key', [
    ('protocols: {field: {params: CONFIG/field.yaml, distance_m: [5, -1], '
     'los_rate_deg_s: [0]}}', 'distance_m'),
    ('protocols: {field: {params: CONFIG/field.yaml, distance_m: [5], '
     'los_rate_deg_s: [0], water: [muddy]}}', 'water'),
    ('protocols: {field: {params: CONFIG/field.yaml, distance_m: [5], '
     'los_rate_deg_s: [0], fading: [loud]}}', 'fading'),
    ('protocols: {field: {params: CONFIG/field.yaml, distance_m: [5], '
     "los_rate_deg_s: [0], motion: ['los_sinusoid:-4']}}", 'motion'),
    ('protocols: {field: {params: CONFIG/field.yaml, distance_m: [5]}}', 'los_rate_deg_s'),
    ('protocols: {field: {params: CONFIG/field.yaml, distance_m: [5], los_rate_deg_s: [0], '
     'speed_m_per_s: [0]}}', 'los_rate_deg_s'),
    ('protocols: {field: {params: nowhere.yaml, distance_m: [5], los_rate_deg_s: [0]}}',
     'params'),
    ('protocols: {field: {params: CONFIG/field.yaml, distance_m: [5], los_rate_deg_s: [0], '
     'speeds: [1]}}', 'speeds'),
    ('protocols: {field: {params: CONFIG/field.yaml, distance_m: [5], los_rate_deg_s: [0], '
     'nominal: {distance_m: 7}}}', 'nominal.distance_m'),
    ('protocols: {field: {params: CONFIG/field.yaml, distance_m: 5, los_rate_deg_s: [0]}}',
     'distance_m'),
    ('grid: []', 'protocols'),
])
def test_bad_grid_input_is_a_one_line_error_naming_the_key(tmp_path, capsys, grid, key):
    path = write_grid(tmp_path, grid)
    code = sweep.main(['--grid', str(path), '--runs', '1', '--out', str(tmp_path / 'o')])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert err.startswith('uwoc_sweep: ') and str(path) in err and key in err
    assert 'Traceback' not in err


@pytest.mark.parametrize('argv, key', [
    (['--distance-m', '5,x'], '--distance-m'),
    (['--agent', 'nobody'], 'nobody'),
    (['--agent', 'scanning', '--protocol', 'field'], '--agent scanning'),
    (['--protocol', 'deep'], 'deep'),
    (['--runs', '0'], '--runs'),
    (['--quick', '--runs', '5'], '--quick'),
    (['--set', 'field.fading.coherence_time_s=-1'], 'field.fading.coherence_time_s'),
])
def test_bad_command_line_is_a_one_line_error(tmp_path, capsys, argv, key):
    code = sweep.main([*argv, '--out', str(tmp_path / 'o')])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and key in err, err


def test_quick_is_100_runs():
    args = sweep.build_parser().parse_args(['--quick'])
    _, _, runs = sweep._options(args)
    assert runs == sweep.QUICK_RUNS == 100
    _, _, runs = sweep._options(sweep.build_parser().parse_args([]))
    assert runs == sweep.DEFAULT_RUNS == 1000


def test_sweep_modules_import_no_ros():
    code = ('import sys; import uwoc_ros.analysis.sweep, uwoc_ros.core.control.agent_pairs; '
            'assert not [m for m in sys.modules if m.startswith(("rclpy", "dask"))], '
            'sorted(m for m in sys.modules if m.startswith(("rclpy", "dask")))')
    subprocess.run([sys.executable, '-c', code], check=True)
