"""The int8 accuracy bound on a small benchmark: the shipped R-ViT on a simulated palpation.

These tests, and the one of ``encoder_threads`` in tests/test_force_estimator_node.py, run in a
pytest process of their own (``own_process``, apart in ``make test``). In a shared xdist worker,
after them, the worker was lost while it started a later test's subprocess ("node down: Not
properly terminated", in 9 of 11 full runs; none in 2 runs of the suite before they existed, nor
in one run without either). What they share is an OpenVINO encoder on two threads in the test
process; the cause is not found yet. Run serially, the whole suite passes with them.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from test_sim_rig import SHORT

from dafoes_ros.cli import sim as sim_cli
from dafoes_ros.cli.main import main
from dafoes_ros.errors import ModelError
from dafoes_ros.learning.constants import INT8_MAX_RISE
from dafoes_ros.learning.data import (
    DataConfig,
    DatasetStats,
    ForceDataset,
    SourceConfig,
    VisualConfig,
    build_datasets,
)
from dafoes_ros.learning.evaluation import predict
from dafoes_ros.learning.evaluation.contact import in_contact
from dafoes_ros.learning.evaluation.int8 import calibration_frames, card_section, qualify_int8
from dafoes_ros.learning.inference import export
from dafoes_ros.learning.inference.backend import ENGINES, choose_backend
from dafoes_ros.learning.models import load_checkpoint, model_from_checkpoint
from dafoes_ros.sim.scene import scene_from_dict

SHIPPED = Path(__file__).resolve().parents[1] / 'models' / 'rvit-mixed.pt'
pytestmark = pytest.mark.own_process


@pytest.fixture(scope='module')
def palpation(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three simulated palpation clips (their dataset folder)."""
    scene = scene_from_dict({**SHORT, 'camera': {'width': 160, 'height': 120}})
    made = sim_cli.simulate(scene, 3, tmp_path_factory.mktemp('int8') / 'sim')
    return made[0][1].parent


def test_int8_runs_only_where_the_in_contact_rmse_rises_at_most_3_percent(palpation: Path,
                                                                          tmp_path: Path) -> None:
    root = palpation
    ckpt = load_checkpoint(SHIPPED)
    model = model_from_checkpoint(ckpt)
    visual = VisualConfig.from_dict(ckpt['image_pipeline'])
    data = DataConfig(sources=(SourceConfig(str(root)),), held_out_clips=(),
                      test_clips=1, val_fraction=0.0, window=model.config.window, visual=visual,
                      cache_dir=str(tmp_path / 'frames'))
    splits = build_datasets(data)
    stats = DatasetStats.from_dict(ckpt['normalization'])
    test, train = (ForceDataset(ds.clips, stats, window=ds.window, frames=ds.frames, visual=ds.visual)
                   for ds in (splits.test, splits.train))
    calibration = calibration_frames(train, visual, count=16)
    assert len(calibration) == 16
    std = ckpt['normalization']['force_std']
    reports = []
    for engine in ENGINES:  # onnxruntime's QDQ model, and NNCF's (transformer scheme) for OpenVINO
        report = qualify_int8(model, test, ckpt['normalization'], visual, calibration, engine=engine)
        reports.append(report)
        assert report.engine == engine
        # recompute the int8 figure independently from the stored file
        int8 = model_from_checkpoint(ckpt)
        folder = export.export_onnx(int8.encoder, int8.config.image_size).parent
        int8.encoder = export.load_exported(folder / report.file, engine, 'int8')
        clips = predict(int8, test, ckpt['normalization'], passes=1, visual=visual, progress=False)
        target = np.concatenate([c.target for c in clips])
        pred = np.concatenate([c.mean_prediction for c in clips])
        mask = in_contact(target)
        assert report.contact_samples == mask.sum() > 20
        assert report.rmse_contact_int8_n == pytest.approx(np.sqrt(np.mean((pred[mask] - target[mask]) ** 2)))
        assert report.rise == pytest.approx(report.rmse_contact_int8_n / report.rmse_contact_float32_n - 1)
        assert report.passed == (report.rise <= INT8_MAX_RISE)
        if report.passed:
            chosen = choose_backend(model_from_checkpoint(ckpt), engine, force_std=std, int8=True)
            assert (chosen.name, chosen.compute) == (engine, 'int8')
        else:
            with pytest.raises(ModelError, match='refused'):
                choose_backend(model_from_checkpoint(ckpt), engine, force_std=std, int8=True)
    assert reports[0].file.endswith('.onnx') and reports[1].file.endswith('.xml')
    card = card_section({'backend': 'onnxruntime', 'compute': 'int8', 'description': 'x', 'parity_n': None,
                         'int8': [r.to_dict() for r in reports]})
    for report in reports:
        assert f'int8 on {report.engine}' in card and f"{report.rmse_contact_int8_n:.4f}" in card
    assert card.count('qualified') == sum(r.passed for r in reports)


def test_evaluate_qualifies_int8_on_every_engine_and_writes_the_card(palpation: Path, tmp_path: Path) -> None:
    out = tmp_path / 'eval'
    argv = ['evaluate', str(SHIPPED), '--source', str(palpation), '--out', str(out), '--backend', 'auto',
            '--int8', '--passes', '1', '--no-plots', '--no-progress']
    assert main(argv) == 0
    backend = json.loads((out / 'summary.json').read_text())['encoder_backend']
    assert [q['engine'] for q in backend['int8']] == list(ENGINES)
    card = (out / 'model_card_backend.md').read_text()
    for q in backend['int8']:
        assert f"int8 on {q['engine']}" in card and f"{q['rmse_contact_int8_n']:.4f}" in card
    if any(q['passed'] for q in backend['int8']):  # auto then weighed the int8 encoders too
        assert 'int8' in backend['description']


def test_a_failed_nncf_quantization_names_the_file_and_why(tmp_path: Path) -> None:
    bogus = tmp_path / 'encoder.onnx'
    bogus.write_bytes(b'not an onnx model')
    frames = [np.zeros((3, 32, 32), np.float32)]
    why = r'openvino int8 quantization of .*encoder\.onnx failed: .*NNCF exited with'
    with pytest.raises(ModelError, match=why):
        export.quantize_int8(bogus, frames, 'openvino')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['encoder.onnx']  # nothing half-written is left
    assert 'nncf' not in sys.modules  # it ran in a process of its own: torch here is not hooked
