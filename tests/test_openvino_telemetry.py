"""OpenVINO runs here with its telemetry off: no thread of it, nothing of it written under the home folder."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_an_openvino_encoder_starts_no_telemetry_and_writes_nothing_home(tmp_path: Path) -> None:
    code = textwrap.dedent(
        """
        import sys, threading
        import numpy as np, torch
        from dafoes_ros.learning.inference.export import openvino_runner
        onnx = sys.argv[1]
        torch.onnx.export(torch.nn.Linear(4, 2), (torch.zeros(1, 4),), onnx, dynamo=False,
                          input_names=['images'])
        out = openvino_runner(onnx)(np.ones((1, 4), np.float32))
        assert out.shape == (1, 2), out.shape
        print(sorted(t.name for t in threading.enumerate()))
        """
    )
    home = tmp_path / 'home'
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if k != 'OPENVINO_TELEMETRY_OPTOUT'}
    result = subprocess.run([sys.executable, '-c', code, str(tmp_path / 'linear.onnx')], cwd=ROOT,
                            env={**env, 'HOME': str(home)}, capture_output=True, text=True, timeout=180,
                            check=False)  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "['MainThread']"
    assert not (home / 'intel').exists()  # openvino-telemetry's client id and stats
