"""The ``dafoes`` command line: sources, split overrides, --print-config, help defaults, progress bars."""

from __future__ import annotations

import argparse
import dataclasses
import io
from pathlib import Path

import pytest
import yaml

from dafoes_ros import progress
from dafoes_ros.cli import train
from dafoes_ros.cli.main import COMMANDS, HelpFormatter, _usage, build_parser, has_default, main
from dafoes_ros.cli.options import sources_from_args
from dafoes_ros.learning.data import AugmentConfig, DataConfig, ReaderOptions, SourceConfig, VisualConfig
from dafoes_ros.learning.models import ModelConfig
from dafoes_ros.learning.training import TrainConfig
from dafoes_ros.learning.training.experiment import load_experiment


def _train_args(*argv: str) -> argparse.Namespace:
    return build_parser('train').parse_args(['--out', 'unused', *argv])


def test_sources_take_a_format_each_and_paths_with_colons(tmp_path: Path) -> None:
    args = _train_args('--source', 'data/run:2024', '--format', 'dvrk', '--source', 'plain',
                       '--source', 'x:dafoes', '--format', 'dvrk')
    assert sources_from_args(args.source) == [
        {'path': 'data/run:2024', 'format': 'dvrk'},
        {'path': 'plain', 'format': 'dafoes'},
        {'path': 'x:dafoes', 'format': 'dvrk'},  # an explicit --format: the path is taken as given
    ]


def test_the_older_path_colon_format_only_where_unambiguous(tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'rig:dvrk').mkdir()  # a folder whose name ends in ':dvrk' is a path, not a format
    args = _train_args('--source', 'data/dvrk:dvrk', '--source', 'rig:dvrk', '--source', 'take:3',
                       '--source', 'C:/data')
    assert sources_from_args(args.source) == [
        {'path': 'data/dvrk', 'format': 'dvrk'},
        {'path': 'rig:dvrk', 'format': 'dafoes'},
        {'path': 'take:3', 'format': 'dafoes'},
        {'path': 'C:/data', 'format': 'dafoes'},
    ]


@pytest.mark.parametrize('argv', [['--format', 'dvrk', '--source', 'a'], ['--source', 'a', '--format', 'dvrk',
                                                                           '--format', 'dafoes']])
def test_a_format_without_its_source_is_refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['train', '--out', 'unused', *argv]) == 2
    assert 'give it right after the --source it describes' in capsys.readouterr().err


def test_split_options_override_the_config(tmp_path: Path) -> None:
    config = tmp_path / 'exp.yaml'
    data = {'sources': [{'path': 'a'}], 'split': 'random', 'augment': False, 'held_out_clips': ['x'],
            'occlude': ['RP']}
    config.write_text(yaml.safe_dump({'data': data}))
    args = _train_args('--config', str(config), '--split', 'stiffness', '--held-out', 'a/c1', 'c2',
                       '--occlude', 'FS', 'RQ', '--augment')
    data = load_experiment(args.config, train.overrides_from_args(args)).data
    assert (data.split, data.held_out_clips, data.occlude, data.augment) == (
        'stiffness', ('a/c1', 'c2'), ('FS', 'RQ'), True)
    cleared = load_experiment(config, train.overrides_from_args(_train_args('--occlude', '--no-augment')))
    assert (cleared.data.occlude, cleared.data.augment, cleared.data.held_out_clips) == ((), False, ('x',))
    kept = load_experiment(config, train.overrides_from_args(_train_args())).data
    assert (kept.split, kept.occlude) == ('random', ('RP',))


def test_an_unknown_occlusion_group_names_the_known(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['train', '--out', 'unused', '--source', 'a', '--occlude', 'XX', '--dry-run']) == 1
    err = capsys.readouterr().err
    assert "data.occlude: unknown occlusion group 'XX'" in err and 'FS' in err


def test_print_config_is_the_schema_with_every_default(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['train', '--print-config']) == 0  # exits before --out is required, like --help
    text = capsys.readouterr().out
    doc = yaml.safe_load(text)
    assert set(doc) == {'data', 'model', 'train'}
    for cls, section in ((DataConfig, doc['data']), (SourceConfig, doc['data']['sources'][0]),
                         (ReaderOptions, doc['data']['sources'][0]['reader']),
                         (AugmentConfig, doc['data']['augmentation']), (VisualConfig, doc['data']['visual']),
                         (ModelConfig, doc['model']), (TrainConfig, doc['train'])):
        assert list(section) == [f.name for f in dataclasses.fields(cls)], cls
    assert '# Frames dropped at the start and at the end of each clip (reference: 20).' in text
    assert '# Adam learning rate (paper: 2e-4).' in text
    # filled in with a path, the printed file is the defaults
    doc['data']['sources'][0]['path'] = 'scenes'
    exp = load_experiment(None, doc)
    assert exp.train == TrainConfig()
    assert exp.data.sources == (SourceConfig('scenes'),) and exp.data.augmentation == AugmentConfig()
    assert (exp.data.split, exp.data.val_fraction, exp.data.visual) == ('random', 0.1, VisualConfig())


def test_every_help_shows_its_defaults() -> None:
    checked = 0
    for command in COMMANDS:
        parser = build_parser(command)
        formatter = HelpFormatter(parser.prog)
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        for sub in (p for a in subs for p in a.choices.values()):
            assert sub.formatter_class is HelpFormatter, (command, sub.prog)
        actions = [*parser._actions, *(x for a in subs for p in a.choices.values() for x in p._actions)]
        for action in actions:
            if not has_default(action) or action.help == argparse.SUPPRESS:
                continue
            text = formatter._get_help_string(action) or ''
            assert 'default' in text, (command, action.option_strings, action.default)
            checked += action.default == 0
        assert '--no-progress' in parser.format_help(), command
    assert checked  # zero defaults (evaluate --workers 0) are shown too


def test_the_usage_says_what_demo_does(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['--help']) == 0
    line = next(r for r in capsys.readouterr().out.splitlines() if r.strip().startswith('demo'))
    assert 'simulate' in line and 'train' in line and 'evaluate' in line
    assert '--no-progress' in _usage()


def test_progress_bars_only_on_a_terminal_and_never_with_no_progress(monkeypatch: pytest.MonkeyPatch) -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.setattr('sys.stderr', io.StringIO())
    bar = progress.progress(range(3), desc='x')
    assert bar.disable and list(bar) == [0, 1, 2]  # a disabled bar still iterates, updates, closes
    assert not progress.progress(range(3), enabled=True).disable
    monkeypatch.setattr('sys.stderr', Tty())
    assert progress.active() and not progress.active(False)
    with progress.progress(total=2, desc='y') as bar:
        bar.update(2)
    assert 'y: 100%' in progress.sys.stderr.getvalue()
    progress.set_enabled(False)
    try:
        assert not progress.active() and not progress.active(True)
    finally:
        progress.set_enabled(True)


def test_no_progress_switches_bars_off_for_the_command_only(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[bool] = []
    monkeypatch.setattr(train, 'run', lambda args: seen.append(progress.globally_enabled()) or 0)
    assert main(['train', '--out', 'unused', '--no-progress']) == 0
    assert main(['train', '--out', 'unused']) == 0
    assert seen == [False, True] and progress.globally_enabled()
