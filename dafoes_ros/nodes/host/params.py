"""Typed node parameters: ROS 2 parameter YAML files, overrides and config dataclasses.

One path for every node: a config dataclass declares one parameter per field (nested
dataclasses become ``outer.inner`` names, as ROS 2 flattens nested YAML maps); values
come from overrides (YAML ``node_name: ros__parameters:`` files or a dict) or defaults.
Types follow ROS 2: an override must have the type of the default (``1`` is not a valid
value for a double parameter; write ``1.0``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Collection, Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar, get_type_hints

import yaml

from dafoes_ros.errors import ParameterError
from dafoes_ros.nodes.host import param_yaml

ParamValue = bool | int | float | str | list[bool] | list[int] | list[float] | list[str]

C = TypeVar('C')

_SCALARS: tuple[type, ...] = (bool, int, float, str)


def type_name(value: Any) -> str:
    """ROS 2 name of a parameter value's type (``double``, ``integer_array``, ...)."""
    names = {bool: 'bool', int: 'integer', float: 'double', str: 'string'}
    if isinstance(value, (list, tuple)):
        kinds = {type(v) for v in value}
        if len(kinds) == 1 and next(iter(kinds)) in names:
            return f'{names[next(iter(kinds))]}_array'
        return 'array' if value else 'empty_array'
    return names.get(type(value), type(value).__name__)


def check_default(node: str, name: str, default: Any) -> ParamValue:
    """Return ``default`` as a parameter value (tuples become lists), or raise.

    Raises:
        ParameterError: ``default`` is not a bool, int, float, str or a list of one of them.

    """
    if isinstance(default, tuple):
        default = list(default)
    kinds = {type(v) for v in default} if isinstance(default, list) else {type(default)}
    if len(kinds) > 1 or not kinds <= set(_SCALARS):
        raise ParameterError(f'node {node!r}: parameter {name!r} has unsupported default {default!r}')
    value: ParamValue = default
    return value


def check_value(node: str, name: str, default: ParamValue, value: Any, source: str) -> ParamValue:
    """Return ``value`` if it has the type of ``default``, else raise a clear error.

    Raises:
        ParameterError: Naming node, parameter, expected type, value and its source.

    """
    expected = type_name(default)
    if isinstance(default, (list, tuple)):
        ok = isinstance(value, (list, tuple)) and (
            not value
            or (not default and len({type(v) for v in value}) == 1 and type(value[0]) in _SCALARS)
            or (default and all(type(v) is type(default[0]) for v in value))
        )
        if ok:
            return list(value)
    elif type(value) is type(default):
        return value
    raise ParameterError(
        f'node {node!r}: parameter {name!r} expects {expected}, got {type_name(value)} '
        f'{value!r} (from {source})'
    )


def _flatten(prefix: str, tree: Mapping[str, Any], out: dict[str, Any]) -> None:
    for key, value in tree.items():
        full = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, Mapping):
            _flatten(full, value, out)
        else:
            out[full] = value


def load_yaml_overrides(path: Path | str, node: str) -> dict[str, Any]:
    """Read the parameters for ``node`` from a ROS 2 parameter YAML file.

    Sections ``/**``, ``node``, and ``/node`` apply, in that order (later wins). Scalars are
    typed as rcl types them (:mod:`~dafoes_ros.nodes.host.param_yaml`).

    Raises:
        ParameterError: The file is missing, not YAML, or not ``name: ros__parameters:``.

    """
    path = Path(path)
    try:
        doc = param_yaml.load(path.read_text(encoding='utf-8'))
    except OSError as exc:
        raise ParameterError(f'{path}: cannot read parameter file: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ParameterError(f'{path}: not valid YAML: {exc}') from None
    if not isinstance(doc, Mapping):
        raise ParameterError(f'{path}: top level must map node names to ros__parameters')
    out: dict[str, Any] = {}
    for key in ('/**', node, f'/{node}'):
        section = doc.get(key)
        if section is None:
            continue
        if not isinstance(section, Mapping) or not isinstance(section.get('ros__parameters'), Mapping):
            raise ParameterError(f'{path}: section {key!r} must hold a ros__parameters map')
        _flatten('', section['ros__parameters'], out)
    return out


class ParameterSet:
    """The declared parameters of one node, with the overrides given to it.

    ``overrides`` maps a parameter name to its value and where the value came from.
    """

    def __init__(self, node: str, overrides: Mapping[str, tuple[Any, str]] | None = None) -> None:
        self.node = node
        self._overrides = dict(overrides or {})
        self.values: dict[str, ParamValue] = {}

    def declare(self, name: str, default: ParamValue) -> ParamValue:
        """Declare ``name`` with ``default``; return the override or the default.

        Raises:
            ParameterError: Declared twice, unsupported default type, or wrong override type.

        """
        if name in self.values:
            raise ParameterError(f'node {self.node!r}: parameter {name!r} declared twice')
        default = check_default(self.node, name, default)
        value = default
        if name in self._overrides:
            given, source = self._overrides[name]
            value = check_value(self.node, name, default, given, source)
        self.values[name] = value
        return value

    def undeclared(self) -> list[str]:
        """Override names that no declaration used (likely typos)."""
        return sorted(set(self._overrides) - set(self.values))


def declare_dataclass(
    declare: Callable[[str, ParamValue], ParamValue],
    cls: type[C],
    prefix: str = '',
    exclude: Collection[str] = (),
) -> C:
    """Build ``cls`` from parameters, calling ``declare(name, default)`` per field.

    Nested dataclass fields recurse with ``prefix.field``; tuple fields become lists for
    declaration and tuples again in the instance. Fields named in ``exclude`` (without the
    prefix) are not parameters: they keep their defaults (a value the node sets from another
    parameter, declared once).
    """
    if not dataclasses.is_dataclass(cls):
        raise ParameterError(f'{cls!r} is not a dataclass')
    hints = get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for field in dataclasses.fields(cls):
        if field.name in exclude:
            continue
        name = f'{prefix}.{field.name}' if prefix else field.name
        hint = hints[field.name]
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            kwargs[field.name] = declare_dataclass(declare, hint, name)
            continue
        default = _field_default(cls, field)
        value = declare(name, list(default) if isinstance(default, tuple) else default)
        kwargs[field.name] = tuple(value) if isinstance(default, tuple) and isinstance(value, list) else value
    return cls(**kwargs)


def _field_default(cls: type, field: dataclasses.Field[Any]) -> Any:
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    raise ParameterError(f'{cls.__name__}.{field.name} needs a default to be a parameter')


def merge_overrides(
    files: Iterable[Path | str], node: str, extra: Mapping[str, Any] | None
) -> dict[str, tuple[Any, str]]:
    """Overrides for ``node`` from YAML ``files`` (in order) then ``extra`` (wins), with sources."""
    out: dict[str, tuple[Any, str]] = {}
    for path in files:
        out.update((name, (value, str(path))) for name, value in load_yaml_overrides(path, node).items())
    out.update((name, (value, 'explicit overrides')) for name, value in (extra or {}).items())
    return out
