"""``forceps_sim``: the simulated ESP32 forceps controller as a node of the graph, on a pty.

The board (:class:`~dafoes_ros.devices.forceps.sim.SimulatedEsp32`) speaks the real frames
on a pseudo-terminal and advances by ``step_period_s`` per step: on the in-process host a
timer steps it on the host clock (deterministic); under ``ros2 run`` it runs live, as the
board it stands in for, on a thread of its own stepping on wall time, which asks for
``SCHED_FIFO`` at ``realtime_priority`` (0: normal scheduling; granted or refused, it is logged).
The pty's name changes from run to run, so the node makes ``link`` a symbolic link to it
(default in config/forceps_sim.yaml: ``/tmp/dafoes_forceps_sim``); point
``forceps_bridge`` at it with ``forceps.port`` (``transport: serial``), as
launch/teleop.launch.py does. An old link at that path is replaced; anything else there is
refused. The link is removed on shutdown. An empty ``link`` makes none (the pty is then
:attr:`ForcepsSim.port`). The handle pressure rises from 0 to 1 and back every
``squeeze_period_s``, mapped to grasp and motor by ``map`` as the firmware does.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from dafoes_ros.core.forceps_map import ForcepsMapConfig
from dafoes_ros.devices.forceps.sim import SimulatedEsp32, squeeze
from dafoes_ros.errors import ParameterError
from dafoes_ros.nodes.device_node import deterministic_host, require_positive
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext


@dataclass
class ForcepsSimConfig:
    """Parameters of ``forceps_sim`` (the firmware's pressure map under ``map.``)."""

    link: str = '/tmp/dafoes_forceps_sim'
    step_period_s: float = 0.005
    #: ``SCHED_FIFO`` priority of the board's thread under ``ros2 run`` (0: none).
    realtime_priority: int = 0
    state_rate_hz: float = 100.0
    heartbeat_period_s: float = 0.2
    command_hold_s: float = 0.5
    squeeze_period_s: float = 2.0
    map: ForcepsMapConfig = field(default_factory=ForcepsMapConfig)


class ForcepsSim(Node):
    """Hosts a :class:`SimulatedEsp32` stepped by a timer, reachable at ``link``."""

    NAME = 'forceps_sim'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(ForcepsSimConfig)
        require_positive(
            ctx,
            **{
                name: getattr(cfg, name)
                for name in ('step_period_s', 'state_rate_hz', 'heartbeat_period_s', 'squeeze_period_s')
            },
        )
        self.board = SimulatedEsp32(
            pressure=squeeze(cfg.squeeze_period_s),
            map_config=cfg.map,
            state_rate_hz=cfg.state_rate_hz,
            heartbeat_period_s=cfg.heartbeat_period_s,
            command_hold_s=cfg.command_hold_s,
        )
        ctx.add_on_shutdown(self.board.close)
        #: The pty the board is on, and the link to it ('' when none).
        self.port = self.board.port
        self.link = _make_link(ctx, Path(cfg.link), self.port) if cfg.link else ''
        if self.link:
            ctx.add_on_shutdown(lambda: _remove_link(Path(self.link), self.port))
        if deterministic_host(ctx):
            ctx.create_timer(cfg.step_period_s, self._step)
        else:
            self.board.start(cfg.step_period_s, realtime_priority=cfg.realtime_priority, logger=ctx.logger)
        ctx.logger.info(
            'simulated ESP32 forceps on %s%s', self.port, f' (link {self.link})' if self.link else ''
        )

    def _step(self) -> None:
        self.board.step(self.config.step_period_s)


def _make_link(ctx: NodeContext, link: Path, target: str) -> str:
    """Point the symbolic link ``link`` at ``target``, replacing an old link; return its path."""
    if link.exists() and not link.is_symlink():
        raise ParameterError(
            f'node {ctx.name!r}: parameter link={str(link)!r} exists and is not a symbolic link'
        )
    try:
        if link.is_symlink():
            link.unlink()
        link.symlink_to(target)
    except OSError as exc:
        raise ParameterError(f'node {ctx.name!r}: cannot make link={str(link)!r}: {exc.strerror}') from None
    return str(link)


def _remove_link(link: Path, target: str) -> None:
    """Remove ``link`` if it still points at ``target`` (another board may have taken it over)."""
    if link.is_symlink() and os.readlink(link) == target:
        link.unlink()


main = ros_main(ForcepsSim)
