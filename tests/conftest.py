"""Session-wide test settings."""

from __future__ import annotations

import faulthandler
import signal

import pytest


def pytest_configure(config: pytest.Config) -> None:
    """A test process ended by SIGTERM writes every thread's stack first (faulthandler already does
    so for crashes): a test worker that dies says where it was."""
    faulthandler.register(signal.SIGTERM, all_threads=True, chain=True)


@pytest.fixture(autouse=True, scope='session')
def _encoder_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Exported encoders go to a temporary folder, never to the user's cache."""
    mp = pytest.MonkeyPatch()
    mp.setenv('DAFOES_ENCODER_CACHE', str(tmp_path_factory.mktemp('encoder-cache')))
    yield
    mp.undo()
