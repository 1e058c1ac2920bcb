"""Model configuration: one dataclass describes every network of the paper.

Where the paper (Sec. III-C) gives no value, the defaults are the reference
implementation's, except where noted:

- ``feature_dim`` 512: per-frame feature after the encoder's projection (reference value).
- ResNet50 features are **globally pooled** (2048 values), not flattened to 2048 x 8 x 8 as in
  the reference (whose single 131,072 -> 512 layer holds 67 M parameters and ties the model
  to one image size); the encoder is torchvision's intact ResNet50 (``resnet_depth`` 18 or 34
  gives a smaller one for quick experiments and tests).
- ``lstm_hidden`` 12 and ``lstm_layers`` 2 ("2 LSTM blocks"): the reference's width, as one
  stacked two-layer LSTM started from a zero state (deterministic).
- ``mlp_hidden`` (84, 180, 50): the paper's MLP decoder; FC is that decoder on the state
  alone, as the paper says (the reference's FC is 500-1000-1000-500-50, set ``mlp_hidden``
  to get it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

from dafoes_ros.errors import DafoesError, ModelError

T = TypeVar('T')

#: Names of the models whose decoder is recurrent (they take a window of frames).
RECURRENT_MODELS = frozenset({'rcnn', 'rvit'})
#: torchvision ResNets the CNN encoders can use.
RESNET_DEPTHS = (18, 34, 50)
#: Names of the models whose frame encoder is a ViT.
VIT_MODELS = frozenset({'vit', 'rvit'})
#: Names of the models that take no image.
STATE_ONLY_MODELS = frozenset({'fc'})


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """Everything needed to rebuild a force model (stored in checkpoints)."""

    name: str = 'cnn'
    state_dim: int = 54
    image_size: int = 256
    sequence_length: int = 5
    feature_dim: int = 512
    #: torchvision ResNet of the CNN encoders: 50 (the paper's), or 18/34 for quick experiments.
    resnet_depth: int = 50
    mlp_hidden: tuple[int, ...] = (84, 180, 50)
    lstm_hidden: int = 12
    lstm_layers: int = 2
    vit_patch_size: int = 16
    vit_dim: int = 1024
    vit_depth: int = 6
    vit_heads: int = 16
    vit_mlp_dim: int = 2048
    dropout: float = 0.1
    #: Local file with torchvision weights for the encoder backbone ('' = random init).
    encoder_weights: str = ''

    def __post_init__(self) -> None:
        positive = ('state_dim', 'image_size', 'sequence_length', 'feature_dim', 'lstm_hidden',
                    'lstm_layers', 'vit_patch_size', 'vit_dim', 'vit_depth', 'vit_heads', 'vit_mlp_dim')
        for field in positive:
            value = getattr(self, field)
            if not isinstance(value, int) or value < 1:
                raise ModelError(f'model config: {field} must be a positive integer, got {value!r}')
        if not all(isinstance(h, int) and h > 0 for h in self.mlp_hidden):
            raise ModelError(f'model config: mlp_hidden must hold positive integers, got {self.mlp_hidden!r}')
        if self.resnet_depth not in RESNET_DEPTHS:
            raise ModelError(
                f'model config: resnet_depth must be one of {RESNET_DEPTHS}, got {self.resnet_depth!r}'
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ModelError(f'model config: dropout must be in [0, 1), got {self.dropout!r}')
        if self.recurrent and self.feature_dim < self.state_dim:
            raise ModelError(
                f'model config: feature_dim {self.feature_dim} is smaller than state_dim {self.state_dim}; '
                'recurrent models zero-pad the state to the feature size'
            )
        if self.name in VIT_MODELS:
            if self.image_size % self.vit_patch_size:
                raise ModelError(
                    f'model config: image_size {self.image_size} is not a multiple of vit_patch_size '
                    f'{self.vit_patch_size}'
                )
            if self.vit_dim % self.vit_heads:
                raise ModelError(
                    f'model config: vit_dim {self.vit_dim} is not a multiple of vit_heads {self.vit_heads}'
                )

    @property
    def recurrent(self) -> bool:
        """Whether the decoder is the LSTM one (RCNN, RViT)."""
        return self.name in RECURRENT_MODELS

    @property
    def uses_images(self) -> bool:
        """Whether the model takes images (all but FC)."""
        return self.name not in STATE_ONLY_MODELS

    @property
    def window(self) -> int:
        """Number of frames (and states) one prediction looks at."""
        return self.sequence_length if self.recurrent else 1

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (lists, not tuples) for checkpoints and YAML."""
        return to_plain_dict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ModelConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        return dataclass_from_dict(cls, data, 'model config')


def to_plain_dict(obj: Any) -> dict[str, Any]:
    """A dataclass as a dict of plain values (tuples become lists)."""
    return {
        k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(obj).items()
    }


def dataclass_from_dict(
    cls: type[T], data: Mapping[str, Any], what: str, error: type[DafoesError] = ModelError
) -> T:
    """Build dataclass ``cls`` from ``data``, turning lists into tuples where the default is one.

    Raises:
        DafoesError: ``error``, on keys that ``cls`` does not have, naming ``what`` and the keys.

    """
    names = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise error(f'{what}: unknown keys {unknown}; known: {sorted(names)}')
    values = {}
    for key, value in data.items():
        default = names[key].default
        values[key] = tuple(value) if isinstance(default, tuple) and isinstance(value, list) else value
    return cls(**values)
