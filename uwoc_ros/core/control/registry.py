"""What the paper's controllers and the field controllers share: a registry of names (some
registered by a module imported on first use) and a controller's memory as JSON-compatible
data (what a restarted node saves and puts back).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
import importlib
from typing import Any

import numpy as np


class Registry:
    """Controllers by name: the built-in ones, and those a module registers when imported.

    Parameters
    ----------
    kind : str
        What the errors call an entry (``'controller'``, ``'field controller'``).
    names : tuple of str
        The names the registry accepts, in the order the errors list them.
    factories : mapping
        Name → factory of the controllers defined with the registry.
    lazy_modules : mapping
        Name → the module that registers that controller when imported (e.g. osqp's MPC).
    """

    def __init__(self, kind: str, names: tuple[str, ...], factories: Mapping[str, Callable],
                 lazy_modules: Mapping[str, str]) -> None:
        self.kind = kind
        self.names = names
        self._factories = dict(factories)
        self._lazy_modules = dict(lazy_modules)

    def register(self, name: str, factory: Callable) -> None:
        """Add a controller under ``name``."""
        self._factories[name] = factory

    def factory(self, name: str) -> Callable:
        """The factory of ``name``, importing its module on first use.

        Raises
        ------
        ValueError
            For an unknown name (listing the known ones) or a module that cannot be imported.
        """
        if name not in self._factories and name in self._lazy_modules:
            try:
                importlib.import_module(self._lazy_modules[name])
            except ModuleNotFoundError as error:
                raise ValueError(f'{self.kind} {name!r} is not available: {error}') from error
        try:
            return self._factories[name]
        except KeyError as error:
            raise ValueError(f'unknown {self.kind} {name!r}; known: '
                             f'{", ".join(self.names)}') from error


def encode_value(value: Any) -> Any:
    """A controller state value as JSON-compatible data (arrays with their dtype)."""
    if isinstance(value, np.ndarray):
        return {'array': value.tolist(), 'dtype': str(value.dtype)}
    if isinstance(value, tuple):
        return {'tuple': [encode_value(v) for v in value]}
    if isinstance(value, list):
        return [encode_value(v) for v in value]
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def decode_value(value: Any) -> Any:
    """The inverse of :func:`encode_value`."""
    if isinstance(value, dict) and 'array' in value:
        return np.asarray(value['array'], dtype=value.get('dtype', 'float64'))
    if isinstance(value, dict) and 'tuple' in value:
        return tuple(decode_value(v) for v in value['tuple'])
    if isinstance(value, list):
        return [decode_value(v) for v in value]
    return value


def memory_state(controller: Any, size_key: str, size: int) -> dict[str, Any]:
    """``controller``'s memory (its ``state_attributes``) as JSON-compatible data.

    ``size_key`` names the batch dimension in the state (``'batch'``, ``'runs'``).
    """
    return {'controller': controller.name, size_key: size,
            'values': {name: encode_value(getattr(controller, name, None))
                       for name in controller.state_attributes}}


def restore_memory(controller: Any, state: Mapping[str, Any], kind: str, size_key: str,
                   size: int) -> None:
    """Put a :func:`memory_state` of a controller of the same name and size back.

    Nothing is set unless every attribute is present and every array has its shape.

    Raises
    ------
    ValueError
        If the state is of another controller or size, lacks an attribute, or an array has
        another shape than the controller's.
    """
    name = controller.name
    if state.get('controller') != name or state.get(size_key) != size:
        raise ValueError(f'state of {kind} {state.get("controller")!r} ({size_key} '
                         f'{state.get(size_key)}) cannot restore {name!r} ({size_key} '
                         f'{size})')
    values = state.get('values', {})
    missing = [key for key in controller.state_attributes if key not in values]
    if missing:
        raise ValueError(f'{name} state lacks {", ".join(missing)}')
    decoded = {key: decode_value(values[key]) for key in controller.state_attributes}
    for key, value in decoded.items():
        current = getattr(controller, key, None)
        if isinstance(current, np.ndarray) and np.shape(value) != current.shape:
            raise ValueError(f'{name} state {key}: shape {np.shape(value)}, '
                             f'expected {current.shape}')
    for key, value in decoded.items():
        setattr(controller, key, value)
