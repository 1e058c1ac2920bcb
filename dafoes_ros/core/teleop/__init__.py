"""Teleoperation core: Touch X stylus -> Elfin3 joint commands, and the forceps grasp.

- :class:`TeleopController` — per 5 ms cycle: clutch, leader -> follower mapping (scale,
  calibrated frame rotation), workspace box, rate limit, differential IK with joint position
  and velocity limits, a final guard, watchdogs (stale leader -> hold, the leader reference
  kept through a short outage; force over limit -> stop until re-engaged).
  :meth:`TeleopController.step` returns a :class:`TeleopCommand`: the joints actually
  commanded and every clamp or refusal of the cycle, all counted.
- :class:`GraspCommander` — handle pressure -> grasp (the linear map of
  :mod:`dafoes_ros.core.forceps_map`) with range and rate limits.
- :class:`TeleopConfig` — all parameters, nested dataclasses (``mapping.scale``, ...).
"""

from dafoes_ros.core.teleop.config import (
    GraspConfig,
    MappingConfig,
    SafetyConfig,
    TeleopConfig,
    WorkspaceConfig,
)
from dafoes_ros.core.teleop.controller import Mode, TeleopCommand, TeleopController
from dafoes_ros.core.teleop.grasp import GraspCommand, GraspCommander
from dafoes_ros.core.teleop.workspace import Workspace

__all__ = [
    'GraspCommand',
    'GraspCommander',
    'GraspConfig',
    'MappingConfig',
    'Mode',
    'SafetyConfig',
    'TeleopCommand',
    'TeleopConfig',
    'TeleopController',
    'Workspace',
    'WorkspaceConfig',
]
