"""The teleoperation graph against simulated devices, on the in-process host.

:func:`simulated_teleop` is the loop: ``touch_x_sim`` (the simulated Touch X, stepped at its
own rate on the host clock) -> ``touch_x_bridge`` -> ``teleop`` (its servo loop stepped by the
host clock, autostarted) -> ``elfin_sim`` (the simulated Elfin3 controller, starting in
:data:`~dafoes_ros.core.kinematics.ELFIN3_HOME`). Without the F/T chain, ``teleop`` servos
without a force (``loop.require_force: false``). :func:`simulated_rig` adds the other devices
(and requires the force), as launch/teleop.launch.py does with ``sim:=true``: ``ft_sim`` (the
simulated SRI box, loaded by the tool's weight at the arm's pose) -> ``ft_sensor`` ->
``ft_compensation``, ``forceps_sim`` (the simulated ESP32 on a pty) <-> ``forceps_bridge``,
and ``camera`` on its simulated source. The links between the devices and their nodes are the
real loopback TCP and pty protocols; free loopback ports are picked. Everything runs on the
host's clock except the F/T box, which streams on wall time: run :func:`simulated_rig` on a
host with ``realtime=True``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from dafoes_ros.core.kinematics import ELFIN3_HOME
from dafoes_ros.devices.touch_x.motion import Motion
from dafoes_ros.devices.touch_x.sim import SimulatedTouchX
from dafoes_ros.nodes.camera import Camera
from dafoes_ros.nodes.elfin_sim import ElfinSim
from dafoes_ros.nodes.forceps_bridge import ForcepsBridge
from dafoes_ros.nodes.forceps_sim import ForcepsSim
from dafoes_ros.nodes.ft_compensation import FtCompensation
from dafoes_ros.nodes.ft_sensor import FtSensor
from dafoes_ros.nodes.ft_sim import FtSim, tool_model
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.teleop import Teleop
from dafoes_ros.nodes.touch_x_bridge import TouchXBridge
from dafoes_ros.nodes.touch_x_sim import TouchXSim

Parameters = Mapping[str, Any]

#: The Elfin3 replies wait this long in the in-process host's cycles (s): the simulated
#: controller answers from a thread of a possibly busy machine, and simulated time does not
#: move meanwhile, so a long wait is no missed deadline there.
IN_PROCESS_EXCHANGE_TIMEOUT_S = 0.5


@dataclass
class SimulatedTeleop:
    """The nodes and the simulated leader of :func:`simulated_teleop`."""

    host: InProcessHost
    leader: SimulatedTouchX
    robot: ElfinSim
    bridge: TouchXBridge
    teleop: Teleop
    operator: TouchXSim

    def close(self) -> None:
        """Shut the host down (the simulated Touch X stops with its node)."""
        self.host.shutdown()


def simulated_teleop(
    host: InProcessHost,
    motion: Motion,
    *,
    teleop_parameters: Parameters | None = None,
    operator_parameters: Parameters | None = None,
    require_force: bool = False,
) -> SimulatedTeleop:
    """Add the simulated teleoperation loop to ``host``; the simulated Touch X plays ``motion``.

    ``operator_parameters`` go to ``touch_x_sim`` (e.g. ``hand.enabled``); its port is wired here.
    ``require_force``: ``teleop`` servos only with a live compensated force (the F/T chain of
    :func:`simulated_rig`).
    """
    robot = host.add_node(
        ElfinSim, parameters={'port': 0, 'sim.initial_joints_rad': [float(v) for v in ELFIN3_HOME]}
    )
    bridge = host.add_node(TouchXBridge, parameters={'server.port': 0})
    operator = host.add_node(
        TouchXSim, parameters={**(operator_parameters or {}), 'sender.port': bridge.server.port}
    )
    operator.leader.set_motion(motion)
    wiring = {
        'elfin.port': robot.port,
        'autostart': True,
        'loop.require_force': require_force,
        'loop.exchange_timeout_s': IN_PROCESS_EXCHANGE_TIMEOUT_S,
    }
    teleop = host.add_node(Teleop, parameters={**wiring, **(teleop_parameters or {})})
    return SimulatedTeleop(host, operator.leader, robot, bridge, teleop, operator)


@dataclass
class SimulatedRig:
    """The nodes of :func:`simulated_rig`."""

    loop: SimulatedTeleop
    ft_box: FtSim
    ft_sensor: FtSensor
    compensation: FtCompensation
    board: ForcepsSim
    forceps: ForcepsBridge
    camera: Camera

    def close(self) -> None:
        """Shut the host down (every simulated peer stops with its node)."""
        self.loop.close()


def simulated_rig(
    host: InProcessHost,
    motion: Motion,
    *,
    forceps_link: str = '',
    parameters: Mapping[str, Parameters] | None = None,
) -> SimulatedRig:
    """Add the whole simulated rig to ``host`` (a ``realtime=True`` one: the F/T box runs on wall time).

    Args:
        host: The host.
        motion: What the simulated Touch X plays.
        forceps_link: Symbolic link ``forceps_sim`` makes to its pty (empty: none, the
            bridge opens the pty itself).
        parameters: Per node name, overrides (``teleop``, ``ft_compensation``, ``camera``,
            ...). ``ft_sim`` takes the tool model (gravity, load, tool frames) of
            ``ft_compensation``, so that compensation at rest leaves the noise alone.

    """
    given = parameters or {}

    def params(name: str, **wiring: Any) -> dict[str, Any]:
        return {**given.get(name, {}), **wiring}

    loop = simulated_teleop(host, motion, teleop_parameters=params('teleop'), require_force=True)
    compensation = host.add_node(FtCompensation, parameters=params('ft_compensation'))
    model = tool_model(host.contexts[FtCompensation.NAME].parameters.values)
    ft_box = host.add_node(FtSim, parameters=params('ft_sim', **model, port=0))
    ft_sensor = host.add_node(
        FtSensor,
        parameters=params('ft_sensor', **{'sensor.host': ft_box.config.host, 'sensor.port': ft_box.port}),
    )
    board = host.add_node(ForcepsSim, parameters=params('forceps_sim', link=forceps_link))
    forceps = host.add_node(
        ForcepsBridge,
        parameters=params(
            'forceps_bridge', **{'forceps.transport': 'serial', 'forceps.port': board.link or board.port}
        ),
    )
    camera = host.add_node(Camera, parameters=params('camera', **{'camera.source': 'sim'}))
    return SimulatedRig(loop, ft_box, ft_sensor, compensation, board, forceps, camera)
