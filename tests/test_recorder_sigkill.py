"""A real ``dafoes record --realtime`` process: SIGKILL leaves a bag readable to its last chunk
(as it is, and after ``repair_bag`` into a new bag); SIGTERM and SIGINT close it cleanly."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from bagcheck import bag_info, complete_messages, mcap_messages, rosbags_messages, stamp_ns, topic_counts

from dafoes_ros.formats import topics
from dafoes_ros.recording.bag_reader import BagReader
from dafoes_ros.recording.mcap_scan import is_complete
from dafoes_ros.recording.reindex import repair_bag

REPO = Path(__file__).resolve().parents[1]
CHUNK_INTERVAL_S = 0.25
STATE_PERIOD_NS = 5_000_000
FRAME_PERIOD_NS = round(1e9 / 30)


def _params(tmp_path: Path, storage: str) -> Path:
    path = tmp_path / 'params.yaml'
    doc = {
        'recorder': {'ros__parameters': {'storage': storage, 'chunk_interval_s': CHUNK_INTERVAL_S}},
        'synthetic_source': {'ros__parameters': {'camera': {'width': 160, 'height': 120}}},
    }
    path.write_text(yaml.safe_dump(doc))
    return path


def _record_and_signal(tmp_path: Path, storage: str, sig: int) -> tuple[Path, int, str]:
    """Start a 60 s realtime recording, send ``sig`` once about 2 MB are on disk.

    Returns the bag, the exit status and what the command printed.
    """
    out = tmp_path / 'bags'
    params = _params(tmp_path, storage)
    cmd = [sys.executable, '-m', 'dafoes_ros.cli.main', 'record', '--duration', '60', '--realtime']
    cmd += ['--out', str(out), '--name', 'rec', '--params', str(params)]
    cmd += ['--material', 'ecoflex_00_30', '--operator', 'tester']
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    file = out / 'rec' / ('rec_0.mcap' if storage == 'mcap' else 'rec_0.db3')
    deadline = time.monotonic() + 60
    try:
        while not (file.exists() and file.stat().st_size > 2_000_000):
            if proc.poll() is not None:
                pytest.fail(f'recording exited early ({proc.returncode}): {proc.communicate()[1]}')
            if time.monotonic() > deadline:
                pytest.fail('recording wrote under 2 MB in 60 s')
            time.sleep(0.05)
        os.kill(proc.pid, sig)
        stdout, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return out / 'rec', proc.returncode, stdout


def _check_contiguous(messages: list, topic: str, period_ns: int) -> list[int]:
    stamps = [stamp_ns(m) for t, _, m in messages if t == topic]
    assert [b - a for a, b in itertools.pairwise(stamps)] == [period_ns] * (len(stamps) - 1), topic
    return stamps


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkilled_recording_is_readable_up_to_its_last_chunk(tmp_path: Path, storage: str) -> None:
    bag, status, _ = _record_and_signal(tmp_path, storage, signal.SIGKILL)
    assert status == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()  # the process never got to close the bag
    file = bag / 'rec_0.mcap'
    if storage == 'mcap':
        assert not is_complete(file)
        on_disk = complete_messages(file)  # mcap's own reader, up to the cut
    before = sorted((p.name, p.stat().st_size) for p in bag.iterdir())
    with BagReader(bag) as reader:
        assert any('no metadata.yaml' in w for w in reader.warnings)
        direct = [(c.topic, t) for c, t, _ in reader.raw_messages()]
    repaired = repair_bag(bag, tmp_path / 'repaired').out
    assert sorted((p.name, p.stat().st_size) for p in bag.iterdir()) == before  # input untouched
    bag = repaired

    messages = rosbags_messages(bag)  # every message decodes
    counts = topic_counts(messages)
    assert set(counts) == {
        topics.RIG_STATE,
        topics.FORCE_COMPENSATED,
        topics.CAMERA_IMAGE,
        topics.CAMERA_INFO,
    }
    states = _check_contiguous(messages, topics.RIG_STATE, STATE_PERIOD_NS)  # no gap up to the end
    _check_contiguous(messages, topics.FORCE_COMPENSATED, STATE_PERIOD_NS)
    frames = _check_contiguous(messages, topics.CAMERA_IMAGE, FRAME_PERIOD_NS)
    assert len(states) >= 100 and abs(len(frames) - len(states) * 30 / 200) <= 2
    assert all(
        m.width == 160 and len(m.data) == 160 * 120 * 3 for t, _, m in messages if t == topics.CAMERA_IMAGE
    )
    info = bag_info(bag)
    assert info['version'] == 9 and info['message_count'] == len(messages)
    assert info['custom_data']['material'] == 'ecoflex_00_30' and info['custom_data']['operator'] == 'tester'
    if storage == 'mcap':
        assert [(t, s) for t, s, _ in on_disk] == [(t, s) for t, s, _ in messages] == direct
        assert topic_counts(mcap_messages(bag)) == counts


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_sigint_close_the_bag_with_nothing_lost(tmp_path: Path, sig: int) -> None:
    bag, status, stdout = _record_and_signal(tmp_path, 'mcap', sig)
    assert status == 0 and '(interrupted)' in stdout
    assert is_complete(bag / 'rec_0.mcap') and sorted(p.name for p in bag.iterdir()) == [
        'metadata.yaml',
        'rec_0.mcap',
    ]
    counts = topic_counts(rosbags_messages(bag))
    for topic, count in counts.items():
        assert f'{topic}' in stdout and f'{count:>7d} recorded / {count} published' in stdout
    assert counts[topics.RIG_STATE] >= 100 and bag_info(bag)['custom_data']['operator'] == 'tester'
