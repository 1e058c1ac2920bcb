"""Real-time priority for the serving threads of the simulated peers.

The simulated peers stand in for separate machines: their timing must not degrade when
this machine is loaded, or a peer would tell the software under test what no real device
ever does (a controller that misses its own servo timeout, a sensor whose frames bunch up).
Each serving thread of a live peer asks for ``SCHED_FIFO`` with :func:`request_thread_priority`.
"""

from __future__ import annotations

import logging
import os
import threading


def request_thread_priority(priority: int, logger: logging.Logger) -> bool:
    """Ask the OS to schedule the calling thread ``SCHED_FIFO`` at ``priority``; say whether it did.

    Logs the grant (INFO) or the refusal (WARNING: no ``CAP_SYS_NICE``, ``ulimit -r`` too low,
    a priority outside 1-99, another OS); the thread then keeps normal scheduling. Never raises.

    Args:
        priority: 1-99; 0 or less asks for nothing (and logs nothing).
        logger: Where to say what happened (the thread's name is in the message).

    Returns:
        True when the thread now runs ``SCHED_FIFO`` at ``priority``.

    """
    if priority <= 0:
        return False
    name = threading.current_thread().name
    if not hasattr(os, 'sched_setscheduler'):
        logger.warning('%s: no real-time priority on this OS; normal scheduling', name)
        return False
    try:
        os.sched_setscheduler(threading.get_native_id(), os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, OverflowError) as exc:
        logger.warning('%s: real-time priority %d refused (%s); normal scheduling', name, priority, exc)
        return False
    logger.info('%s: real-time scheduling, SCHED_FIFO priority %d', name, priority)
    return True
