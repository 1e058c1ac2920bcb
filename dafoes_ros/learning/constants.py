"""Names and defaults of the learning layer that need no torch.

Each is declared here once and imported by the module that implements it, so that the
command line can list them (``dafoes <command> --help``) without importing torch.
"""

from __future__ import annotations

#: The registered force models, in registry order (:mod:`dafoes_ros.learning.models.registry`).
MODELS = ('fc', 'cnn', 'vit', 'rcnn', 'rvit')
#: Dataset formats a source can have.
FORMATS = ('dafoes', 'dvrk')
#: The paper's clip splits.
SPLITS = ('random', 'stiffness', 'structure')
#: Where the live estimator encodes frames: on its worker thread, in a worker process, or in the
#: frame callback.
ENCODERS = ('thread', 'process', 'inline')
#: Encoder precisions the live estimator can be asked for.
PRECISIONS = ('auto', 'measure', 'float32', 'bfloat16', 'float16')
#: What runs the frame encoder: torch, an ONNX export in onnxruntime or OpenVINO, or the fastest
#: of those that match torch (``auto``).
BACKENDS = ('torch', 'onnxruntime', 'openvino', 'auto')
#: The most an int8 encoder may raise the in-contact RMSE on the test clips (relative).
INT8_MAX_RISE = 0.03
#: The checkpoint a training run writes after every epoch (what ``--resume`` continues).
LAST_CHECKPOINT = 'last.pt'
#: Paper: peaks (maxima and minima) at least 150 readings apart (5 s at 30 Hz).
PEAK_DISTANCE = 150
#: Label |F| above which a sample is in contact (N): 15 times the simulated F/T noise (0.02 N).
CONTACT_N = 0.3
