"""A fast block-YAML emitter for rosbag2's metadata, text-identical to :func:`dump_yaml`'s.

``metadata.yaml`` is rewritten every two seconds while a bag records; PyYAML's pure-Python
emitter takes ~15 ms for a pair's 16 topics, which on a 2-core machine is longer than the
quiet half period of a 100 Hz loop (benchmarks/README.md, issue 17 item 4). The document is
nested mappings and sequences of strings, integers, booleans and None, and most strings
repeat from one rewrite to the next: this emitter writes the layout itself and asks PyYAML
only how to write a string it has not seen (cached), so its text is PyYAML's. Anything else
(a float, a multi-line or long string, a key that is not a plain identifier) makes it
return None and the caller uses PyYAML.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
import re
from typing import Any

#: Strings longer than this are left to PyYAML (its line width and simple-key rules).
MAX_STRING = 100
_PLAIN_KEY = re.compile(r'[A-Za-z_][A-Za-z0-9_]*\Z')


class _UnsupportedError(Exception):
    """The document holds something this emitter does not write like PyYAML."""


def block_yaml(data: Any, scalar: Callable[[str], str]) -> str | None:
    """``data`` as block YAML (2-space indent, sequences indented under their key, ``~`` for
    None, empty collections as ``[]`` / ``{}``), or None when it holds anything else than
    mappings with identifier keys, sequences, ints, bools, None and short one-line strings.

    ``scalar(text)`` gives the YAML of one string as PyYAML writes it (cached by the caller).
    """
    lines: list[str] = []
    try:
        if isinstance(data, dict) and data:
            _mapping(data, 0, lines, scalar)
        elif isinstance(data, list) and data:
            _sequence(data, 0, lines, scalar)
        else:
            return None
    except _UnsupportedError:
        return None
    return '\n'.join(lines) + '\n'


def _value(value: Any, scalar: Callable[[str], str]) -> str | None:
    """The inline text of a scalar or empty collection, None for a non-empty collection."""
    if value is None:
        return '~'
    if value is True:
        return 'true'
    if value is False:
        return 'false'
    kind = type(value)
    if kind is int:
        return str(value)
    if kind is str:
        if len(value) > MAX_STRING or '\n' in value or '\r' in value:
            raise _UnsupportedError
        return scalar(value)
    if kind is dict:
        return None if value else '{}'
    if kind is list:
        return None if value else '[]'
    raise _UnsupportedError


def _mapping(data: dict, indent: int, lines: list[str], scalar, first: str | None = None
             ) -> None:
    pad = ' ' * indent
    for index, (key, value) in enumerate(data.items()):
        if type(key) is not str or not _PLAIN_KEY.match(key):
            raise _UnsupportedError
        lead = first if index == 0 and first is not None else pad
        text = _value(value, scalar)
        if text is not None:
            lines.append(f'{lead}{key}: {text}')
        elif type(value) is dict:
            lines.append(f'{lead}{key}:')
            _mapping(value, indent + 2, lines, scalar)
        else:
            lines.append(f'{lead}{key}:')
            _sequence(value, indent + 2, lines, scalar)


def _sequence(data: list, indent: int, lines: list[str], scalar) -> None:
    pad = ' ' * indent
    for item in data:
        text = _value(item, scalar)
        if text is not None:
            lines.append(f'{pad}- {text}')
        elif type(item) is dict:
            _mapping(item, indent + 2, lines, scalar, first=f'{pad}- ')
        else:
            raise _UnsupportedError      # a sequence in a sequence: left to PyYAML


def cached_scalar(dump: Callable[[Any], str]) -> Callable[[str], str]:
    """``scalar(text)`` for :func:`block_yaml` from a whole-document dumper: the string as
    the value of a one-key mapping, as PyYAML writes it there (memoised)."""
    @lru_cache(maxsize=4096)
    def scalar(text: str) -> str:
        out = dump({'k': text})
        if not out.startswith('k: ') or out.count('\n') != 1:
            raise _UnsupportedError
        return out[3:-1]
    return scalar
