"""NNCF's post-training int8 quantization of an ONNX encoder for OpenVINO, as a process of its own.

``python -m dafoes_ros.learning.inference.nncf_quantize ONNX FRAMES.npy OUT.xml [--transformer]``
reads the float32 ONNX encoder, calibrates on the frames (a float32 array [N, 3, S, S]) and
writes the OpenVINO IR (``OUT.xml`` and ``OUT.bin``). It runs apart from the caller because
importing NNCF where torch is installed also imports ``nncf.torch``, which hooks torch's
functions process-wide: a live node or an evaluation must not run on a patched torch (measured:
a later ``torch.multiprocessing`` run in the same process lost its process). The caller is
:func:`dafoes_ros.learning.inference.export.quantize_int8`.
"""

from __future__ import annotations

import argparse
import sys

from dafoes_ros.learning.inference.openvino_import import import_openvino


def main(argv: list[str] | None = None) -> int:
    """Quantize; 0 on success (errors go to stderr, for the caller to report)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('onnx')
    parser.add_argument('frames')
    parser.add_argument('out')
    parser.add_argument('--transformer', action='store_true', help="NNCF's transformer scheme (a ViT)")
    args = parser.parse_args(argv)
    ov = import_openvino()  # first: NNCF's telemetry goes through openvino-telemetry too
    import nncf
    import numpy as np

    batch = np.load(args.frames)
    model = ov.Core().read_model(args.onnx)
    options = {'model_type': nncf.ModelType.TRANSFORMER} if args.transformer else {}
    quantized = nncf.quantize(model, nncf.Dataset([batch[i:i + 1] for i in range(len(batch))]),
                              subset_size=len(batch), **options)
    ov.save_model(quantized, args.out, compress_to_fp16=False)
    return 0


if __name__ == '__main__':
    sys.exit(main())
