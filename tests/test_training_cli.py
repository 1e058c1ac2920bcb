"""``dafoes train`` and ``dafoes evaluate`` end to end on small synthetic DaFoEs and dVRK data."""

from __future__ import annotations

import io
import json
import logging
import shutil
from pathlib import Path

import pytest
import torch
import yaml

from dafoes_ros.cli.main import main
from dafoes_ros.learning.data.synthetic import SyntheticCamera, write_dafoes_scene, write_dvrk_clip
from dafoes_ros.learning.evaluation.contact import CONTACT_MARGIN, NOISE_KEY
from dafoes_ros.learning.inference.ood import IMAGE_LIMIT
from dafoes_ros.learning.models import FORMAT_VERSION, load_checkpoint
from dafoes_ros.learning.training.logs import TrainingLog

TINY_RVIT = {'name': 'rvit', 'vit_patch_size': 8, 'vit_dim': 32, 'vit_depth': 1, 'vit_heads': 2,
             'vit_mlp_dim': 64, 'feature_dim': 64}


@pytest.fixture(scope='module')
def experiment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp('experiment')
    for i in range(3):
        write_dafoes_scene(root / 'dafoes' / f'E_S_C_{i}', 14, camera=SyntheticCamera(), seed=i,
                           metadata={'material': 'E', 'structure': 'S', 'clip_id': str(i)})
    for i in range(3):
        write_dvrk_clip(root / 'dvrk', i, 12, seed=i)
    doc = {
        'data': {'sources': [{'path': str(root / 'dafoes')}, {'path': str(root / 'dvrk'), 'format': 'dvrk'}],
                 'visual': {'size': 32, 'crop': 40}, 'cache_dir': str(root / 'cache'), 'val_fraction': 0.3,
                 'occlude': ['FS']},
        'model': TINY_RVIT,
        'train': {'epochs': 2, 'batch_size': 4, 'num_workers': 0, 'device': 'cpu', 'mse_weight': 1.0},
    }
    file = root / 'experiment.yaml'
    file.write_text(yaml.safe_dump(doc))
    return file


def test_train_then_evaluate(experiment: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'run'
    assert main(['train', '--config', str(experiment), '--out', str(out)]) == 0
    assert 'best validation MSE' in capsys.readouterr().out
    best = load_checkpoint(out / 'best.pt')
    assert best['model_config']['image_size'] == 32 and best['model_config']['sequence_length'] == 5
    assert best['state_layout']['occluded_indices'] == list(range(6))
    assert best['image_pipeline']['size'] == 32 and len(best['normalization']['state_mean']) == 54
    split = best['split']  # the run's clips, for evaluation never to test on a trained one
    assert split['mode'] == 'random' and len(split['test']) == 2  # one per source
    assert not set(split['test']) & set(split['train'] + split['val'])
    assert len(split['train'] + split['val'] + split['test']) == 6
    assert main(['train', '--config', str(experiment), '--out', str(out), '--epochs', '3', '--resume']) == 0
    assert load_checkpoint(out / 'last.pt')['epoch'] == 3
    # the image features' training statistics, from best.pt's weights, in both checkpoints
    best, last = load_checkpoint(out / 'best.pt'), load_checkpoint(out / 'last.pt')
    assert len(best['ood']['feature_mean']) == TINY_RVIT['feature_dim'] and best['ood']['feature_samples'] > 0
    assert last['ood'] == best['ood'] and best['ood']['feature_distance_p99'] > 0

    report = tmp_path / 'eval'
    code = main(['evaluate', str(out / 'best.pt'), '--config', str(experiment), '--out', str(report),
                 '--split', 'all', '--passes', '2', '--rate-passes', '3', '--device', 'cpu'])
    assert code == 0
    assert 'RMSE' in capsys.readouterr().out
    summary = json.loads((report / 'summary.json').read_text())
    assert set(summary['datasets']) == {'dafoes', 'dvrk'}
    assert len(summary['datasets']['dvrk']['clips']) == 3
    assert summary['passes'] == 2 and summary['inference']['passes'] == 3
    assert set(summary['inference']['streaming']) == {'frame_step_ms', 'state_step_ms'}
    assert summary['overall']['rmse_N']['overall'] > 0
    assert len(list((report / 'plots').glob('*.png'))) == 6
    for source in summary['datasets'].values():  # the data it was trained on is not outside it
        ood = source['out_of_distribution']
        assert ood['samples'] > 0 and ood['feature_distance_mean'] < IMAGE_LIMIT and not ood['far_outside']
        assert 'in_contact_rmse_N' in source and set(summary['baselines'][next(iter(summary['datasets']))]) \
            == {'zero', 'training_mean'}

    # --store-dead-band writes the summary's out-of-contact noise into the checkpoint, nothing else
    stored = shutil.copy(out / 'best.pt', tmp_path / 'stored.pt')
    noise_run = ['evaluate', str(stored), '--config', str(experiment), '--out', str(tmp_path / 'noise'),
                 '--split', 'all', '--passes', '1', '--rate-passes', '0', '--no-plots', '--store-dead-band']
    assert main(noise_run) == 0
    noise = json.loads((tmp_path / 'noise' / 'summary.json').read_text())['out_of_contact_noise']
    assert noise['margin_samples'] == CONTACT_MARGIN
    after = load_checkpoint(stored)
    assert {k: after[NOISE_KEY][k] for k in noise} == noise and after[NOISE_KEY]['measured_on']
    assert all(torch.equal(v, best['model_state'][k]) for k, v in after['model_state'].items())


def test_dry_run_prints_parameter_counts(experiment: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['train', '--config', str(experiment), '--out', 'unused', '--model', 'fc', '--dry-run']) == 0
    assert capsys.readouterr().out.startswith('fc: 0.03 M parameters')


def test_bad_configs_and_checkpoints_fail_clearly(experiment: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump({'data': {'sources': []}, 'modle': {}}))
    assert main(['train', '--config', str(bad), '--out', str(tmp_path)]) == 1
    assert "unknown sections ['modle']" in capsys.readouterr().err
    old = tmp_path / 'old.pt'
    torch.save({'format_version': 0, 'model_state': {}}, old)
    assert main(['evaluate', str(old), '--config', str(experiment), '--out', str(tmp_path)]) == 1
    assert f'{old}: format version 0, this software reads version {FORMAT_VERSION}' in capsys.readouterr().err


@pytest.fixture(scope='module')
def fc_experiment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A state-only experiment (fast): three DaFoEs clips, no validation clip."""
    root = tmp_path_factory.mktemp('fc')
    for i in range(3):
        write_dafoes_scene(root / 'scenes' / f'E_S_C_{i}', 14, seed=i,
                           metadata={'material': 'E', 'structure': 'S', 'clip_id': str(i)})
    doc = {'data': {'sources': [{'path': str(root / 'scenes')}], 'val_fraction': 0.0},
           'model': {'name': 'fc'},
           'train': {'epochs': 2, 'batch_size': 4, 'num_workers': 0, 'device': 'cpu'}}
    file = root / 'experiment.yaml'
    file.write_text(yaml.safe_dump(doc))
    return file


def _epochs(out: Path) -> list[int]:
    lines = (out / 'metrics.csv').read_text().splitlines()
    assert lines[0].startswith('epoch,')
    return [int(line.split(',')[0]) for line in lines[1:]]


def test_train_refuses_an_earlier_run_unless_resume_or_overwrite(
        fc_experiment: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'run'
    train = ['train', '--config', str(fc_experiment), '--out', str(out)]
    assert main(train) == 0
    # no validation clip: the best checkpoint's error is the training set's, and it says so
    assert 'best training (no validation set) MSE' in capsys.readouterr().out
    assert _epochs(out) == [1, 2]
    first = load_checkpoint(out / 'last.pt')
    assert 'optimizer' in first and first['epoch'] == 2

    assert main(train) == 1
    err = capsys.readouterr().err
    files = 'best.pt, last.pt, metrics.csv, tensorboard, training.json'
    assert f'{out} holds an earlier training run ({files})' in err
    assert '--resume' in err and '--overwrite' in err
    assert _epochs(out) == [1, 2] and load_checkpoint(out / 'last.pt')['epoch'] == 2

    # a run that stopped between its metrics row and its checkpoint: the row is written again once
    with (out / 'metrics.csv').open('a') as f:
        f.write('3,9.9,9.9\n')
    assert main([*train, '--resume', '--epochs', '4']) == 0
    assert _epochs(out) == [1, 2, 3, 4]
    last = load_checkpoint(out / 'last.pt')
    assert last['epoch'] == 4 and last['global_step'] == 2 * first['global_step']
    assert main([*train, '--resume', '--epochs', '4']) == 1
    assert 'already holds epoch 4 of 4; give --epochs above 4' in capsys.readouterr().err
    assert main([*train, '--resume', '--overwrite']) == 2  # one or the other
    capsys.readouterr()

    (out / 'notes.txt').write_text('mine')
    assert main([*train, '--overwrite', '--epochs', '1']) == 0
    assert _epochs(out) == [1] and load_checkpoint(out / 'last.pt')['epoch'] == 1
    assert (out / 'notes.txt').read_text() == 'mine'  # only the run's own files are replaced
    assert main(['train', '--config', str(fc_experiment), '--out', str(tmp_path / 'new'), '--resume']) == 1
    assert 'nothing to resume' in capsys.readouterr().err


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize('terminal', [False, True])
def test_one_log_line_per_epoch_where_no_bar_is_drawn(
        terminal: bool, fc_experiment: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture,
        monkeypatch: pytest.MonkeyPatch) -> None:
    if terminal:
        monkeypatch.setattr('sys.stderr', _Terminal())
    caplog.set_level(logging.INFO, logger='dafoes_ros.learning.training.trainer')
    out = str(tmp_path / 'run')
    assert main(['train', '--config', str(fc_experiment), '--out', out, '--epochs', '3']) == 0
    epochs = [r.getMessage().split(':')[0] for r in caplog.records if r.getMessage().startswith('epoch ')]
    assert epochs == ([] if terminal else ['epoch 1/3', 'epoch 2/3', 'epoch 3/3'])


def test_evaluate_on_one_clip_suggests_split_all(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_dafoes_scene(tmp_path / 'data:2024' / 'E_S_C_0', 14, metadata={'material': 'E', 'structure': 'S'})
    source = str(tmp_path / 'data:2024')  # a path with a colon, given with --format
    fast = ['--model', 'fc', '--epochs', '1', '--batch-size', '4', '--loader-workers', '0', '--device', 'cpu']
    run = str(tmp_path / 'run')
    assert main(['train', '--source', source, '--format', 'dafoes', *fast, '--out', run]) == 0
    evaluate = ['evaluate', str(tmp_path / 'run' / 'best.pt'), '--source', source, '--format', 'dafoes',
                '--out', str(tmp_path / 'eval'), '--rate-passes', '0', '--passes', '1', '--device', 'cpu']
    assert main(evaluate) == 1
    err = capsys.readouterr().err
    assert 'the test split holds no samples' in err and 'Give --split all' in err and 'train 1' in err
    assert main([*evaluate, '--split', 'all', '--no-plots']) == 0
    assert json.loads((tmp_path / 'eval' / 'summary.json').read_text())['overall']['clips'] == 1


def test_metrics_csv_keeps_the_epochs_up_to_the_checkpoint(tmp_path: Path) -> None:
    (tmp_path / 'metrics.csv').write_text('epoch,train_mse\n1,0.5\n2,0.4\n3,0.3\n')
    log = TrainingLog(tmp_path, after_epoch=2)
    log.epoch({'epoch': 3, 'train_mse': 0.25})
    log.close()
    rows = (tmp_path / 'metrics.csv').read_text().splitlines()
    assert rows == ['epoch,train_mse', '1,0.5', '2,0.4', '3,0.25']
    log = TrainingLog(tmp_path)  # a fresh run: the earlier rows go, the header follows the new metrics
    log.epoch({'epoch': 1, 'train_mse': 0.9, 'val_mse': 1.0})
    log.close()
    assert (tmp_path / 'metrics.csv').read_text().splitlines() == ['epoch,train_mse,val_mse', '1,0.9,1.0']


def test_a_model_of_one_source_is_never_tested_on_a_clip_it_trained_on(
    experiment: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Trained on the dVRK source alone, evaluated on both: the dVRK test clip is the same."""
    doc = yaml.safe_load(experiment.read_text())
    dvrk = dict(doc['data']['sources'][1])
    run = tmp_path / 'dvrk'
    fast = ['--model', 'fc', '--epochs', '1', '--batch-size', '4', '--workers', '0', '--device', 'cpu',
            '--no-progress']
    assert main(['train', '--source', dvrk['path'], '--format', 'dvrk', *fast, '--out', str(run)]) == 0
    trained = load_checkpoint(run / 'best.pt')['split']
    assert main(['evaluate', str(run / 'best.pt'), '--config', str(experiment), '--out', str(tmp_path / 'e'),
                 '--passes', '1', '--rate-passes', '0', '--no-plots', '--device', 'cpu']) == 0
    summary = json.loads((tmp_path / 'e' / 'summary.json').read_text())
    tested = {f'{name}/{clip}' for name, d in summary['datasets'].items() for clip in d['clips']}
    assert tested and not tested & set(trained['train'] + trained['val'])
    assert 'left out' not in caplog.text  # the split itself keeps them apart; the check is a guard
