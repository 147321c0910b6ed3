"""The field graph's bag stores its scenario (issue 14 item 8): ``uwoc_field_score BAG`` scores
it without ``--params``; ``--params`` of another scenario are refused with one line naming
the keys that differ; a bag without a stored scenario needs ``--params``.

The graph runs on its own ROS_DOMAIN_ID (the ``ros_domain_id`` fixture).
"""

from __future__ import annotations

import json

import pytest
import yaml

from uwoc_ros.analysis.field_bag import main as score_main
from uwoc_ros.analysis.field_bag import score_bag
from uwoc_ros.bag.field_metadata import (
    AGENT_KEY,
    SCENARIO_KEY,
    STEPS_KEY,
    read_field_custom_data,
)
from uwoc_ros.core.world.field_schema import field_config_from_params
from uwoc_ros.params import config_dir, load_params

pytestmark = pytest.mark.graph

TAN = str(config_dir() / 'tan.yaml')
FIELD = str(config_dir() / 'field.yaml')


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count('\n') == 1, err
    return err


def test_field_bag_scores_with_its_stored_scenario_and_refuses_other_params(
        tmp_path, ros_domain_id, capsys):
    """tan.yaml (Δ 0.5 s, not the default field.yaml's): the bag stores its scenario and
    scores alone, as with its --params; other --params are refused naming the keys."""
    from uwoc_ros.graph.field_graph import run_field_graph

    bag = tmp_path / 'bag'
    result = run_field_graph([TAN], 'scanning', 5, 0, 'lockstep', bag, timeout_s=300.0,
                             domain_id=ros_domain_id)
    assert result.complete, (result.stats, result.missing)
    stored = read_field_custom_data(bag)
    assert json.loads(stored[SCENARIO_KEY]) == json.loads(json.dumps(load_params([TAN])))
    assert stored[AGENT_KEY] == 'scanning' and stored[STEPS_KEY] == '5'

    assert score_main([str(bag)]) == 0
    alone = capsys.readouterr().out
    assert 'scenario stored in the bag' in alone and 'scanning' in alone, alone
    assert score_main([str(bag), '--params', TAN]) == 0
    assert capsys.readouterr().out == alone
    config = field_config_from_params(load_params([TAN]), TAN)
    assert score_bag(bag, config) == score_bag(bag, field_config_from_params(
        json.loads(stored[SCENARIO_KEY]), 'stored'))

    assert score_main([str(bag), '--params', FIELD]) == 2
    assert 'differ from the scenario stored in the bag in' in _one_error_line(capsys)
    other = tmp_path / 'seed.yaml'
    other.write_text(yaml.safe_dump({'/**': {'ros__parameters': {'seed': 7}}}))
    assert score_main([str(bag), '--params', TAN, '--params', str(other)]) == 2
    assert 'differ from the scenario stored in the bag in seed' in _one_error_line(capsys)

    # a bag recorded before the scenario was stored: --params needed, then used
    meta = bag / 'metadata.yaml'
    info = yaml.safe_load(meta.read_text())
    info['rosbag2_bagfile_information']['custom_data'] = None
    meta.write_text(yaml.safe_dump(info))
    assert score_main([str(bag)]) == 2
    assert 'stores no scenario' in _one_error_line(capsys)
    assert score_main([str(bag), '--params', TAN, '--agent', 'scanning']) == 0
    assert capsys.readouterr().out.splitlines()[1:] == alone.splitlines()[1:]
