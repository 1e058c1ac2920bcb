"""An experiment file: one YAML with ``data``, ``model`` and ``train`` sections.

::

    data:                      # DataConfig (dafoes_ros.learning.data)
      sources:
        - {path: data/dafoes}
        - {path: data/dvrk, format: dvrk}
      split: random
    model: {name: rvit}        # ModelConfig
    train: {epochs: 100}       # TrainConfig

The data and the model are made consistent here: the window and whether images are read
follow the model; the model's image size and state size follow the data's pipeline.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from dafoes_ros.errors import ModelError
from dafoes_ros.learning.data import DAFOES_TO_STATE, STATE_SIZE, DataConfig, occlusion_indices
from dafoes_ros.learning.models import ModelConfig
from dafoes_ros.learning.training.config import TrainConfig

SECTIONS = ('data', 'model', 'train')


@dataclasses.dataclass(frozen=True)
class Experiment:
    """The three configs of one training run."""

    data: DataConfig
    model: ModelConfig
    train: TrainConfig


def read_yaml(path: Path) -> dict[str, Any]:
    """A YAML mapping from ``path``.

    Raises:
        ModelError: If the file is missing, not YAML, or not a mapping.

    """
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ModelError(f'{path}: cannot read YAML ({exc})') from None
    if not isinstance(doc, dict):
        raise ModelError(f'{path}: expected a mapping at the top level')
    return doc


def data_config(data: Mapping[str, Any], where: str) -> DataConfig:
    """DataConfig from plain data, its ValueErrors turned into ModelError naming ``where``."""
    try:
        return DataConfig.from_dict(dict(data))
    except (ValueError, TypeError) as exc:
        raise ModelError(f'{where}: data: {exc}') from None


def aligned(data: DataConfig, model: ModelConfig) -> tuple[DataConfig, ModelConfig]:
    """Make the data's window/images follow the model, the model's sizes follow the data."""
    model = dataclasses.replace(model, image_size=data.visual.size, state_dim=STATE_SIZE)
    data = dataclasses.replace(data, window=model.window, images=model.uses_images)
    return data, model


def load_experiment(path: Path | None, overrides: Mapping[str, Mapping[str, Any]]) -> Experiment:
    """Read the experiment file (optional) and apply per-section ``overrides``.

    Raises:
        ModelError: On unknown sections or keys, or invalid values, naming the file.

    """
    doc = read_yaml(path) if path is not None else {}
    where = str(path) if path is not None else 'command line'
    unknown = sorted(set(doc) - set(SECTIONS))
    if unknown:
        raise ModelError(f'{where}: unknown sections {unknown}; expected {list(SECTIONS)}')
    sections = {s: {**(doc.get(s) or {}), **overrides.get(s, {})} for s in SECTIONS}
    if not sections['data'].get('sources'):
        raise ModelError(f'{where}: no data sources (give data.sources or --source)')
    data, model = aligned(data_config(sections['data'], where), ModelConfig.from_dict(sections['model']))
    try:
        occlusion_indices(data.occlude)
    except ValueError as exc:
        raise ModelError(f'{where}: data.occlude: {exc}') from None
    return Experiment(data, model, TrainConfig.from_dict(sections['train']))


def state_layout(data: DataConfig) -> dict[str, Any]:
    """The state layout a checkpoint carries: size, 26 -> 54 mapping, occluded slots."""
    return {
        'size': STATE_SIZE,
        'dafoes_to_state': [[src.start, src.stop, dst.start, dst.stop] for src, dst in DAFOES_TO_STATE],
        'occlude': list(data.occlude),
        'occluded_indices': occlusion_indices(data.occlude),
    }
