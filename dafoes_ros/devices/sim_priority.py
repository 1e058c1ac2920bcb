"""Real-time priority for the serving threads of the simulated peers.

The simulated peers stand in for separate machines: their timing must not degrade when
this machine is loaded, or a peer would tell the software under test what no real device
ever does (a controller that misses its own servo timeout, a sensor whose frames bunch up).
Each serving thread of a live peer asks for ``SCHED_FIFO`` with :func:`request_thread_priority`.
"""

from __future__ import annotations

import logging
import threading

from dafoes_ros.realtime.process import realtime_thread


def request_thread_priority(priority: int, logger: logging.Logger) -> bool:
    """Ask the OS to schedule the calling thread ``SCHED_FIFO`` at ``priority``; say whether it did.

    Logs the grant (INFO) or the refusal (WARNING, with the fix); the thread then keeps normal
    scheduling. Never raises. The process's memory is not locked (a peer is not what is under
    test). See :func:`dafoes_ros.realtime.process.realtime_thread`.

    Args:
        priority: 1-99; 0 or less asks for nothing (and logs nothing).
        logger: Where to say what happened (the thread's name is in the message).

    Returns:
        True when the thread now runs ``SCHED_FIFO`` at ``priority``.

    """
    if priority <= 0:
        return False
    report = realtime_thread(priority, lock_memory=False)
    name = threading.current_thread().name
    logger.log(logging.INFO if report.granted else logging.WARNING, '%s: %s', name, report.text)
    return report.granted
