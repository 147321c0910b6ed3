"""The scenario of a field graph run, stored in its bag (rosbag2 ``custom_data`` of
``metadata.yaml``), so that the bag scores on its own (``uwoc_field_score BAG``).

The field recorder (:mod:`uwoc_ros.nodes.field_recorder`) stores, as strings:

* :data:`SCENARIO_KEY`: the merged scenario parameters of its ``params_files`` over
  ``config/paper.yaml`` (:func:`uwoc_ros.params.load_params`), as JSON (sorted keys);
* :data:`FILES_KEY`: the params files (JSON list), :data:`AGENT_KEY`, :data:`RUN_INDEX_KEY`,
  :data:`STEPS_KEY` (−1: the scenario's), :data:`MODE_KEY`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import json
from pathlib import Path
from typing import Any

import yaml

SCENARIO_KEY = 'uwoc_field.scenario'
FILES_KEY = 'uwoc_field.params_files'
AGENT_KEY = 'uwoc_field.agent'
RUN_INDEX_KEY = 'uwoc_field.run_index'
STEPS_KEY = 'uwoc_field.steps'
MODE_KEY = 'uwoc_field.mode'


def scenario_json(flat: Mapping[str, Any]) -> str:
    """The stored form of merged scenario parameters (JSON, sorted keys)."""
    return json.dumps(dict(flat), sort_keys=True)


def field_custom_data(flat: Mapping[str, Any], files: Sequence[str], agent: str,
                      run_index: int, steps: int, mode: str) -> dict[str, str]:
    """The ``custom_data`` of a field graph's bag (module docstring)."""
    return {SCENARIO_KEY: scenario_json(flat), FILES_KEY: json.dumps(list(files)),
            AGENT_KEY: agent, RUN_INDEX_KEY: str(int(run_index)), STEPS_KEY: str(int(steps)),
            MODE_KEY: mode}


def read_field_custom_data(bag_dir: str | Path) -> dict[str, str]:
    """The field keys of a bag's ``metadata.yaml`` ``custom_data`` (empty: none stored).

    Raises
    ------
    ValueError
        If ``metadata.yaml`` is unreadable or its stored scenario is not JSON.
    """
    path = Path(bag_dir) / 'metadata.yaml'
    if not path.is_file():
        return {}
    try:
        info = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as error:
        raise ValueError(f'{path}: unreadable ({" ".join(str(error).split())})') from None
    custom = (info.get('rosbag2_bagfile_information') or {}).get('custom_data') or {}
    stored = {key: str(value) for key, value in custom.items()
              if str(key).startswith('uwoc_field.')}
    if SCENARIO_KEY in stored:
        try:
            json.loads(stored[SCENARIO_KEY])
        except json.JSONDecodeError as error:
            raise ValueError(f'{path}: custom_data {SCENARIO_KEY} is not JSON ({error})') \
                from None
    return stored
