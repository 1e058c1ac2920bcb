"""Whether the int8 encoder may run: its in-contact RMSE on the test clips against float32's.

:func:`qualify_int8` quantizes the encoder's ONNX export for one engine, calibrated on frames
of the calibration set (:func:`calibration_frames`): onnxruntime's static quantization, or
NNCF's for OpenVINO (its transformer scheme for a ViT encoder). It predicts the test set with
the float32 torch encoder and with the int8 one on that engine, and compares the RMSE over the
in-contact samples (label |F| > 0.3 N). The int8 encoder qualifies where it rises by at most
:data:`~dafoes_ros.learning.constants.INT8_MAX_RISE`; the result is stored beside the export
(``int8-<engine>.json``), where :func:`~dafoes_ros.learning.inference.backend.choose_backend`
reads it, and returned for the model card (:func:`card_section`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from dafoes_ros.errors import ModelError
from dafoes_ros.learning.constants import INT8_MAX_RISE
from dafoes_ros.learning.data import VisualConfig
from dafoes_ros.learning.data.visual import normalize_images
from dafoes_ros.learning.evaluation.contact import in_contact
from dafoes_ros.learning.evaluation.evaluate import ClipPredictions, predict
from dafoes_ros.learning.inference import export
from dafoes_ros.learning.inference.backend import int8_record
from dafoes_ros.learning.models import ForceModel
from dafoes_ros.learning.models.config import VIT_MODELS

#: Frames of the calibration set int8 is calibrated on.
CALIBRATION_FRAMES = 32


@dataclasses.dataclass(frozen=True)
class Int8Report:
    """The int8 encoder's accuracy against float32 on the same test samples."""

    engine: str
    file: str
    calibration_frames: int
    contact_samples: int
    rmse_contact_float32_n: float
    rmse_contact_int8_n: float
    rise: float
    passed: bool

    def to_dict(self) -> dict[str, Any]:
        """The JSON record."""
        return dataclasses.asdict(self)


def calibration_frames(dataset: Dataset, visual: VisualConfig,
                       count: int = CALIBRATION_FRAMES) -> list[np.ndarray]:
    """Up to ``count`` preprocessed frames [3, S, S] float32, evenly spaced over ``dataset``."""
    n = len(dataset)  # type: ignore[arg-type]
    out = []
    for i in np.unique(np.linspace(0, n - 1, num=min(count, n)).astype(int)) if n else []:
        image = dataset[int(i)]['image']
        frame = normalize_images(image, visual) if image.dtype == torch.uint8 else image.float()
        out.append(frame.reshape(-1, *frame.shape[-3:])[-1].numpy().astype(np.float32))
    return out


def contact_rmse(clips: Sequence[ClipPredictions]) -> tuple[float, int]:
    """RMSE (all axes) of the mean prediction over the in-contact samples, and their count."""
    target = np.concatenate([c.target for c in clips])
    pred = np.concatenate([c.mean_prediction for c in clips])
    mask = in_contact(target)
    if not mask.any():
        raise ModelError('int8 qualification: the test set has no in-contact sample')
    return float(np.sqrt(np.mean((pred[mask] - target[mask]) ** 2))), int(mask.sum())


def qualify_int8(model: ForceModel, test: Dataset, normalization: Mapping[str, Any], visual: VisualConfig,
                 calibration: Sequence[np.ndarray], *, engine: str = 'onnxruntime', threads: int = 0,
                 batch_size: int = 64) -> Int8Report:
    """Quantize ``model``'s float32 torch encoder, measure both on ``test``, store the verdict.

    Raises:
        ModelError: A model without encoder, one not in torch, no calibration frame, no
            in-contact test sample, or a failed export or quantization.

    """
    encoder = model.encoder
    if encoder is None or isinstance(encoder, export.ExportedEncoder):
        raise ModelError(f'int8 qualification: {model.config.name} needs its torch image encoder')
    onnx_file = export.export_onnx(encoder, model.config.image_size)
    vit = model.config.name in VIT_MODELS
    quantized = export.quantize_int8(onnx_file, calibration, engine, transformer=vit)
    kwargs: dict[str, Any] = {'passes': 1, 'batch_size': batch_size, 'visual': visual, 'progress': False}
    reference, n = contact_rmse(predict(model, test, normalization, **kwargs))
    model.encoder = export.load_exported(quantized, engine, 'int8', threads=threads)
    try:
        got, _ = contact_rmse(predict(model, test, normalization, **kwargs))
    finally:
        model.encoder = encoder
    rise = got / reference - 1.0 if reference > 0 else float('inf')
    report = Int8Report(engine, quantized.name, len(calibration), n, reference, got, rise,
                        rise <= INT8_MAX_RISE)
    export.write_record(onnx_file.parent, int8_record(engine), report.to_dict())
    return report


def card_section(backend: Mapping[str, Any]) -> str:
    """The model card's 'Encoder backend' section from an evaluation summary's ``encoder_backend``."""
    lines = ['## Encoder backend', '',
             f"Evaluated with `{backend['backend']}` ({backend['compute']}): {backend['description']}.", '']
    if backend.get('parity_n') is not None:
        lines += [f"Estimate against torch float32 on the parity probe: {backend['parity_n']:.2e} N.", '']
    reports = backend.get('int8') or []
    for q in reports:
        verdict = 'qualified' if q['passed'] else f'refused (more than {INT8_MAX_RISE * 100:.0f} %)'
        lines += [f"int8 on {q['engine']}:", '',
                  '| precision | in-contact RMSE (N) | samples |', '|---|---|---|',
                  f"| float32 (torch) | {q['rmse_contact_float32_n']:.4f} | {q['contact_samples']} |",
                  f"| int8 ({q['engine']}) | {q['rmse_contact_int8_n']:.4f} | {q['contact_samples']} |", '',
                  f"int8 rise {q['rise'] * 100:+.2f} %, calibrated on {q['calibration_frames']} frames: "
                  f'{verdict}.', '']
    return '\n'.join(lines)
