"""The generated part of docs/graph.md: the topic table and the parameter tables.

Generated from the topic contract, the scenario schema, the node parameter specs and the
packaged defaults, so the reference never drifts (a test compares; ``uwoc_graph
--update-docs docs/graph.md`` rewrites it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import json
from pathlib import Path
from typing import Any

from uwoc_ros.contract.topics import NODES, TOPICS
from uwoc_ros.core.schema import SCENARIO_SCHEMA, ParamSpec
from uwoc_ros.params import NODE_PARAMETERS, nodes_declaring, packaged_defaults


def _range(spec: ParamSpec) -> str:
    parts = []
    if spec.choices:
        parts.append(' \\| '.join(spec.choices))
    if spec.min_value is not None:
        parts.append(('> ' if spec.exclusive_min else '≥ ') + f'{spec.min_value:g}')
    if spec.max_value is not None:
        parts.append(f'≤ {spec.max_value:g}')
    if spec.length:
        parts.append(f'{spec.length} elements')
    return ', '.join(parts)


def _parameter_table(specs: Sequence[ParamSpec], defaults: Mapping[str, Any]) -> list[str]:
    lines = ['| parameter | type | unit | range | default | nodes | description |',
             '|---|---|---|---|---|---|---|']
    for spec in specs:
        default = defaults.get(spec.name, '')
        text = json.dumps(default) if not isinstance(default, str) else f"`'{default}'`"
        if spec.name == 'controller':
            text = '= `controller.name`'
        nodes = nodes_declaring(spec.name)
        where = 'all' if len(nodes) == len(NODES) else ', '.join(nodes)
        lines.append(f'| `{spec.name}` | {spec.type} | {spec.unit} | {_range(spec)} | '
                     f'{text} | {where} | {spec.description} |')
    return lines


def parameter_tables_markdown() -> str:
    """Markdown tables of every parameter: the scenario schema and the node parameters, each
    with its unit, range, packaged default and the nodes that declare it.

    Generated from :data:`uwoc_ros.core.schema.SCENARIO_SCHEMA`,
    :data:`uwoc_ros.params.NODE_PARAMETERS` and the packaged defaults, so docs/graph.md never
    drifts (a test compares).
    """
    out = ['### Scenario parameters (`config/paper.yaml`)', '']
    out += _parameter_table(SCENARIO_SCHEMA, packaged_defaults('/x'))
    out += ['', '### Node parameters (`config/graph.yaml`)', '']
    out += _parameter_table(NODE_PARAMETERS, packaged_defaults('/x'))
    return '\n'.join(out) + '\n'


DOCS_BEGIN = '<!-- BEGIN GENERATED TABLES (uwoc_graph --print-parameter-tables) -->'
DOCS_END = '<!-- END GENERATED TABLES -->'


def topic_table_markdown() -> str:
    """Markdown tables of the topic contract (uwoc_ros/contract/topics.py): the topics, then
    every field with its SI unit and meaning."""
    lines = ['| topic | type | frame_id | publishers | subscribers | QoS | content |',
             '|---|---|---|---|---|---|---|']
    for topic in TOPICS:
        subscribers = ', '.join(topic.subscribers) + ''.join(
            f', {node} (some modes)' for node in topic.optional_subscribers)
        frame = f'`<robot>/{topic.frame}`' if topic.frame else ''
        lines.append(f'| `{topic.name}` | `{topic.type_name}` | {frame} | '
                     f'{", ".join(topic.publishers)} | {subscribers} | {topic.qos.describe()} | '
                     f'{topic.units} |')
    lines += ['', '### Fields and units', '',
              'JointState layouts: `name[i]` labels `position[i]` (velocity and effort are '
              'zeros of the same length, except that `gimbal_angle` carries the rate '
              '`gimbal_rate` as its velocity too, in rad/s: the gimbal as a joint); '
              'PlotJuggler plots `<topic>/<name>/position`, '
              "Foxglove `<topic>.position[<index>]`. Every value is in SI units; the paper's "
              'per-step units are converted with Δ in one place (`uwoc_ros/core/units.py`, '
              "through the contract). `<robot>` is the publishing node's `robot` parameter "
              '(empty: `<namespace>/receiver`, `<namespace>/transmitter` for the transmitter).',
              '',
              '| topic | index | field | unit | meaning |', '|---|---|---|---|---|']
    for topic in TOPICS:
        for index, spec in enumerate(topic.field_specs):
            unit = spec.unit or '-'
            lines.append(f'| `{topic.name}` | {index if topic.fields else ""} | '
                         f'`{spec.name}` | {unit} | {spec.meaning} |')
    return '\n'.join(lines) + '\n'


def generated_docs() -> str:
    """The generated part of docs/graph.md (between :data:`DOCS_BEGIN` and :data:`DOCS_END`)."""
    return ('## Topics (generated from uwoc_ros/contract/topics.py)\n\n' + topic_table_markdown()
            + '\n## Parameters (generated from the specs and config/*.yaml)\n\n'
            + parameter_tables_markdown() + field_graph_markdown())


def field_graph_markdown() -> str:
    """The two-robot field graph's topic and parameter tables (issue 14 item 8)."""
    from uwoc_ros.contract.field_topics import topic_table_markdown as field_topics

    return ('\n## Two-robot field graph: topics (generated from '
            'uwoc_ros/contract/field_topics.py)\n\n' + field_topics()
            + '\n### Two-robot field graph: node parameters (uwoc_ros/params/field_nodes.py)'
            '\n\n' + field_parameter_table_markdown())


def field_parameter_table_markdown() -> str:
    """The field nodes' parameters: type, unit, range, default, the nodes declaring each,
    whether it can be set while running."""
    from uwoc_ros.params.field_nodes import (
        FIELD_NODE_DEFAULTS,
        FIELD_NODE_PARAMETERS,
        FIELD_WRITABLE,
        field_nodes_declaring,
    )

    lines = ['| parameter | type | unit | range | default | nodes | at run time | description |',
             '|---|---|---|---|---|---|---|---|']
    for spec in FIELD_NODE_PARAMETERS:
        default = FIELD_NODE_DEFAULTS[spec.name]
        text = json.dumps(list(default) if isinstance(default, tuple) else default)
        lines.append(f'| `{spec.name}` | {spec.type} | {spec.unit} | {_range(spec)} | `{text}` '
                     f'| {", ".join(field_nodes_declaring(spec.name))} | '
                     f'{"writable" if spec.name in FIELD_WRITABLE else "read-only"} | '
                     f'{spec.description} |')
    return '\n'.join(lines) + '\n'


def update_docs(path: str | Path) -> bool:
    """Rewrite the generated part of ``path``; return whether it changed."""
    path = Path(path)
    text = path.read_text()
    head, rest = text.split(DOCS_BEGIN, 1)
    _, tail = rest.split(DOCS_END, 1)
    new = f'{head}{DOCS_BEGIN}\n{generated_docs()}{DOCS_END}{tail}'
    if new != text:
        path.write_text(new)
    return new != text

