"""Real time: the servo loop and what it shares with the rest of a process.

- :mod:`.buffer` — :class:`RealtimeBuffer`, the newest value handed to the loop
  (``write_from_non_rt`` / ``read_from_rt``, after realtime_tools).
- :mod:`.publisher` — :class:`RealtimeOutbox`, what the loop hands back to the ROS side: the loop
  never waits, a full outbox drops and counts.
- :mod:`.loop` — :class:`PeriodicLoop`, a cycle on an absolute deadline, with its period statistics.
- :mod:`.process` — the process-wide settings (GIL switch interval, ``gc.freeze``, scheduling,
  memory locking), applied and reported in one place.
"""

from dafoes_ros.realtime.buffer import RealtimeBuffer, Sample
from dafoes_ros.realtime.loop import LoopStats, PeriodicLoop, SteppedLoop
from dafoes_ros.realtime.publisher import RealtimeOutbox

__all__ = ['LoopStats', 'PeriodicLoop', 'RealtimeBuffer', 'RealtimeOutbox', 'Sample', 'SteppedLoop']
