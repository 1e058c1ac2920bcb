"""The experiment file's schema as commented YAML, generated from the config dataclasses.

``dafoes train --print-config`` prints it: every key of the ``data``, ``model`` and ``train``
sections with its default, its type and the field's description (the ``#:`` comment above the
field, or its entry under ``Attributes:`` in the class docstring). Nothing here is written by
hand, so the schema cannot fall behind the dataclasses.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import textwrap
from typing import Any

import yaml

from dafoes_ros.learning.data import AugmentConfig, DataConfig, ReaderOptions, SourceConfig, VisualConfig
from dafoes_ros.learning.models import ModelConfig
from dafoes_ros.learning.training.config import TrainConfig

#: Nested dataclasses of each (class, field): shown as their own mapping.
NESTED: dict[tuple[type, str], type] = {
    (DataConfig, 'sources'): SourceConfig,
    (DataConfig, 'augmentation'): AugmentConfig,
    (DataConfig, 'visual'): VisualConfig,
    (SourceConfig, 'reader'): ReaderOptions,
}
SECTIONS: tuple[tuple[str, type], ...] = (
    ('data', DataConfig), ('model', ModelConfig), ('train', TrainConfig),
)
WIDTH = 100
_ATTRIBUTE = re.compile(r'^(\w+)(?: \([^)]*\))?:\s*(.*)$')


def field_docs(cls: type) -> dict[str, str]:
    """Each field's description: its ``#:`` comment in the source, else its docstring attribute."""
    docs: dict[str, str] = {}
    lines = inspect.cleandoc(cls.__doc__ or '').splitlines()
    current = None
    in_attributes = False
    for line in lines:
        if line.strip() == 'Attributes:':
            in_attributes = True
            continue
        if not in_attributes:
            continue
        if line and not line.startswith(' '):
            break  # the next section
        match = _ATTRIBUTE.match(line.strip())
        if line.startswith('    ') and not line.startswith('        ') and match:
            current = match.group(1)
            docs[current] = match.group(2)
        elif current and line.strip():
            docs[current] += ' ' + line.strip()
    try:
        source = inspect.getsource(cls)
    except (OSError, TypeError):
        return docs
    comment: list[str] = []
    for line in source.splitlines():
        text = line.strip()
        if text.startswith('#:'):
            comment.append(text[2:].strip())
            continue
        match = re.match(r'^(\w+)\s*:', text)
        if comment and match:
            docs[match.group(1)] = ' '.join(comment)
        comment = []
    return docs


def _default(field: dataclasses.Field[Any]) -> Any:
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return dataclasses.MISSING


def _plain(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _value(value: Any) -> str:
    """One YAML scalar or flow collection."""
    text = yaml.safe_dump(_plain(value), default_flow_style=True, width=10_000).strip()
    return text.removesuffix('\n...').removesuffix('...').strip()


def _comment(text: str, indent: str) -> list[str]:
    return textwrap.wrap(text, WIDTH - len(indent) - 2, initial_indent=f'{indent}# ',
                         subsequent_indent=f'{indent}# ')


def _lines(cls: type, indent: str) -> list[str]:
    out: list[str] = []
    docs = field_docs(cls)
    for field in dataclasses.fields(cls):
        kind = field.type if isinstance(field.type, str) else getattr(field.type, '__name__', str(field.type))
        note = docs.get(field.name, '')
        if note:
            out += _comment(note, indent)
        nested = NESTED.get((cls, field.name))
        default = _default(field)
        if nested is not None and (cls, field.name) == (DataConfig, 'sources'):
            out += [f'{indent}{field.name}:  # {kind}, required: one entry per dataset', f'{indent}  -']
            out += _lines(nested, indent + '    ')
        elif nested is not None:
            out.append(f'{indent}{field.name}:  # {kind}')
            out += _lines(nested, indent + '  ')
        elif default is dataclasses.MISSING:
            out.append(f'{indent}{field.name}: null  # {kind}, required')
        else:
            out.append(f'{indent}{field.name}: {_value(default)}  # {kind}')
    return out


def experiment_schema() -> str:
    """The experiment file with every key at its default, commented, as YAML text."""
    head = [
        '# dafoes train experiment file (--config): every key with its default, generated from the',
        '# config dataclasses. Give only what differs; unknown keys are an error. Command-line options',
        '# (--source, --split, --held-out, --occlude, --augment, --model, --epochs, ...) override it.',
        '# The data window and whether images are read follow the model; the model\'s image_size and',
        '# state_dim follow data.visual.size and the 54-slot state.',
    ]
    body: list[str] = []
    for name, cls in SECTIONS:
        body += ['', f'{name}:', *_lines(cls, '  ')]
    return '\n'.join(head + body) + '\n'
