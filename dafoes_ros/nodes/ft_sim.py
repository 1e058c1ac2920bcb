"""``ft_sim``: the simulated SRI F/T box as a node of the graph, loaded by the tool's weight.

It serves the SRI AT-command protocol on ``host:port`` (loopback by default; port 0 picks a
free one, see :attr:`FtSim.port`) for ``ft_sensor``. The wrench it streams, in the sensor
frame, is what a contact-free tool weighs at the robot's current pose (from
``joint_states_topic``): ``load`` (mass, centre of mass and biases, as calibrated for
``ft_compensation``) under ``gravity``, through the sensor orientation of the Elfin3 model
with the ``tool`` frames (:func:`~dafoes_ros.core.ft_compensation.load_wrench`), plus the
box's own ``sim.bias`` and Gaussian noise. With ``gravity``, ``load`` and ``tool`` equal to
those of ``ft_compensation``, the compensated force at rest is the noise alone; rather than
copying them, name ``ft_compensation``'s parameter file in ``compensation_file`` (as
config/sim.yaml does for ``sim:=true``): the box then takes ``gravity``, ``load`` and ``tool``
from that file's ``ft_compensation`` section (checked as that node declares them), except
where one of its own ``gravity``, ``load.*``, ``tool.*`` parameters is set to other than its
default: that value wins (a tool model given outright, as the in-process rig of
:mod:`~dafoes_ros.nodes.teleop_graph` gives it; ``compensation_file: ''`` makes all three its
own). Before the first joint state the arm is taken at its zero pose. The box streams on
wall time: run it with ``realtime=True`` on the in-process host. It stands in for a separate
device: under ``ros2 run`` its threads ask for ``SCHED_FIFO`` at ``realtime_priority`` (0:
normal scheduling; granted or refused, it is logged), so that a loaded machine does not
bunch or delay its frames.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dafoes_ros.core.ft_compensation import CompensationConfig, ToolLoad, Vec3, load_wrench
from dafoes_ros.core.kinematics import ToolConfig, elfin3_model
from dafoes_ros.devices.sri_ft.sim import FtSimBox, FtSimConfig
from dafoes_ros.errors import ParameterError
from dafoes_ros.formats import topics
from dafoes_ros.nodes.device_node import peer_priority
from dafoes_ros.nodes.host.entry import ros_main
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.host.params import ParameterSet, declare_dataclass, merge_overrides
from dafoes_ros.nodes.joint_state import ordered_positions
from dafoes_ros.protocols.sri_ft import DEFAULT_PORT

PACKAGE = 'dafoes_ros'
SENSOR_FRAME = 'ft_sensor'
#: The node whose parameter file ``compensation_file`` names.
COMPENSATION_NODE = 'ft_compensation'
#: The parameters ``ft_sim`` shares with ``ft_compensation`` (same names): the tool model.
TOOL_MODEL_PARAMETERS = ('gravity', 'load.', 'tool.')


def tool_model(compensation: Mapping[str, Any]) -> dict[str, Any]:
    """The tool-model entries of ``compensation``, the (flat) parameters of ``ft_compensation``."""
    return {k: v for k, v in compensation.items() if k.startswith(TOOL_MODEL_PARAMETERS)}


def share_dirs() -> list[Path]:
    """Where this package's data files (``config/``, ``launch/``) may be, in the order searched.

    A source checkout (this module's repository, when it holds ``package.xml``), the
    ``share/dafoes_ros`` folder of each ament prefix (``$AMENT_PREFIX_PATH``: a colcon or
    apt install), then the one ``setup.py`` installs into the Python prefix.
    """
    dirs = []
    checkout = Path(__file__).resolve().parents[2]
    if (checkout / 'package.xml').is_file():
        dirs.append(checkout)
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / 'share' / PACKAGE)
    dirs.append(Path(sys.prefix) / 'share' / PACKAGE)
    return dirs


def package_file(path: str) -> Path:
    """``path`` itself if absolute, else the first ``<share dir>/path`` that is a file (:func:`share_dirs`).

    Raises:
        ParameterError: A relative ``path`` found in none of the share directories.

    """
    given = Path(path).expanduser()
    if given.is_absolute():
        return given
    candidates = [d / given for d in share_dirs()]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise ParameterError(
        f'{path}: not found in the {PACKAGE} share directories {[str(d) for d in share_dirs()]}'
    )


@dataclass
class ToolModel:
    """The tool model the box weighs: ``gravity`` and ``load`` (Eq. 2), and the ``tool`` frames."""

    gravity: Vec3
    load: ToolLoad
    tool: ToolConfig


def compensation_tool_model(path: str) -> tuple[Path, ToolModel]:
    """The tool model of the ``ft_compensation`` section of the parameter file ``path``.

    The section is read as ``ft_compensation`` reads it (its own and the ``/**`` parameters,
    typed as that node declares them; parameters it leaves out keep its defaults). Relative
    paths are resolved with :func:`package_file`.

    Raises:
        ParameterError: No such file, not a parameter file, no ``ft_compensation``
            parameters in it, a tool-model parameter of the wrong type or unknown to
            ``ft_compensation`` (a misspelling), or a value ``ft_compensation`` refuses.

    """
    resolved = package_file(path)
    overrides = merge_overrides([resolved], COMPENSATION_NODE, None)
    if not overrides:
        raise ParameterError(f'{resolved}: holds no {COMPENSATION_NODE!r} parameters')
    params = ParameterSet(COMPENSATION_NODE, overrides)
    compensation = declare_dataclass(params.declare, CompensationConfig)
    tool = declare_dataclass(params.declare, ToolConfig, 'tool')
    unknown = [n for n in params.undeclared() if n.startswith(TOOL_MODEL_PARAMETERS)]
    if unknown:
        raise ParameterError(f'node {COMPENSATION_NODE!r}: unknown parameter(s) {unknown} (from {resolved})')
    return resolved, ToolModel(gravity=compensation.gravity, load=compensation.load, tool=tool)


@dataclass
class FtSimSignal(FtSimConfig):
    """The box's signal and faults; by default no bias beyond the tool's own (``load``)."""

    bias: tuple[float, ...] = (0.0,) * 6
    force_noise_std: float = 0.01


@dataclass
class FtSimNodeConfig:
    """Parameters of ``ft_sim`` (the box's signal and faults under ``sim.``)."""

    host: str = '127.0.0.1'
    port: int = DEFAULT_PORT
    #: ``SCHED_FIFO`` priority of the box's threads under ``ros2 run`` (0: none).
    realtime_priority: int = 0
    joint_states_topic: str = topics.ROBOT_JOINT_STATES
    #: ``ft_compensation``'s parameter file (relative: under the package share directory);
    #: when set, its ``gravity``, ``load`` and ``tool`` stand for those of the three below
    #: left at their defaults.
    compensation_file: str = ''
    gravity: Vec3 = (0.0, 0.0, -9.81)
    load: ToolLoad = field(default_factory=ToolLoad)
    tool: ToolConfig = field(default_factory=ToolConfig)
    sim: FtSimSignal = field(default_factory=FtSimSignal)


def _tool_model(cfg: FtSimNodeConfig) -> ToolModel:
    return ToolModel(gravity=cfg.gravity, load=cfg.load, tool=cfg.tool)


def _set_or(own: Any, default: Any, fallback: Any) -> Any:
    """``own`` where it differs from ``default``, else ``fallback``; dataclasses field by field."""
    if dataclasses.is_dataclass(own) and not isinstance(own, type):
        fields = {
            f.name: _set_or(getattr(own, f.name), getattr(default, f.name), getattr(fallback, f.name))
            for f in dataclasses.fields(own)
        }
        return dataclasses.replace(own, **fields)
    return own if own != default else fallback


def _flat(obj: Any, prefix: str = '') -> dict[str, Any]:
    """The leaves of a dataclass by parameter name (``load.mass``)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            out.update(_flat(value, f'{prefix}{f.name}.'))
        else:
            out[f'{prefix}{f.name}'] = value
    return out


class FtSim(Node):
    """Hosts an :class:`FtSimBox` whose load follows the robot's joints."""

    NAME = 'ft_sim'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.config = cfg = ctx.declare_config(FtSimNodeConfig)
        if cfg.compensation_file:
            try:
                source, model = compensation_tool_model(cfg.compensation_file)
            except ParameterError as exc:
                raise ParameterError(f'node {ctx.name!r}: parameter compensation_file: {exc}') from None
            own, default = _tool_model(cfg), _tool_model(FtSimNodeConfig())
            used = _set_or(own, default, model)
            self.config = cfg = dataclasses.replace(cfg, gravity=used.gravity, load=used.load, tool=used.tool)
            kept = sorted(k for k, v in _flat(own).items() if v != _flat(default)[k])
            ctx.logger.info(
                '%s: tool model of %s%s', ctx.name, source, f' but its own {", ".join(kept)}' if kept else ''
            )
        self.robot = elfin3_model(cfg.tool)
        self._gravity = np.asarray(cfg.gravity, dtype=float)
        self.joints_received = 0
        self.joints_invalid = 0
        #: The noise-free wrench of the tool at the last pose (read by the box's thread).
        self.applied = self._weight(np.zeros(self.robot.n_joints))
        self.box = FtSimBox(
            cfg.sim,
            source=self._source,
            host=cfg.host,
            port=cfg.port,
            realtime_priority=peer_priority(ctx, cfg.realtime_priority),
        )
        self.box.logger = ctx.logger
        self.port = self.box.start()
        ctx.add_on_shutdown(self.box.stop)
        ctx.create_subscription(
            'sensor_msgs/msg/JointState', cfg.joint_states_topic, self._on_joints, depth=1
        )
        ctx.logger.info('simulated SRI F/T box on %s:%d', cfg.host, self.port)

    def _source(self, _t: float) -> list[float]:
        return list(self.applied)

    def _weight(self, joints: np.ndarray) -> np.ndarray:
        rotation = self.robot.fk(joints, SENSOR_FRAME).rotation
        return load_wrench(self.config.load, rotation, self._gravity)

    def _on_joints(self, msg: Any) -> None:
        positions = ordered_positions(msg, self.robot.joint_names)
        if positions is None:
            self.joints_invalid += 1
            if self.joints_invalid == 1:
                self.ctx.logger.warning(
                    'ft_sim: joint state on %s without the Elfin3 joints, ignored (counted)',
                    self.config.joint_states_topic,
                )
            return
        self.joints_received += 1
        self.applied = self._weight(positions)


main = ros_main(FtSim)
