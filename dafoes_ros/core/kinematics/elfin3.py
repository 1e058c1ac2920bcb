"""Han's Robot Elfin3 with the forceps tool, from the vendor's ``elfin_description`` URDF.

The joint table (origins, limits, velocity limits) is :mod:`dafoes_ros.devices.elfin.spec`'s; every joint is
revolute about its local z axis. Two fixed frames hang on the flange: the F/T sensor's
measuring frame and the forceps tip (the model's ``tool`` frame).

The forceps offset is NOT known from any drawing: the default is a plausible straight rod of
0.25 m along the flange z axis (sensor, control box and laparoscopic shaft together) with the
tip frame parallel to the flange. The real offset must be calibrated on the rig (pivot
calibration of the tip) and given through :class:`ToolConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from dafoes_ros.core.kinematics.chain import JointSpec, RobotModel, placement_xyz_rpy
from dafoes_ros.devices.elfin.spec import ELFIN3_JOINTS, FLANGE_OFFSET_Z

#: The home configuration (rad, with the default tool): forceps pointing straight down
#: (``q5 = pi - q3 + q2``), tip at (0.30, 0.0, 0.04) m in the base frame, elbow up and the
#: forearm about level. The default teleoperation workspace
#: (:class:`dafoes_ros.core.teleop.WorkspaceConfig`, the paper's 150 x 100 x 30 mm box) is
#: centred on this tip, and the home is chosen so that the whole box is reachable with margin:
#: every point of a grid over it is solved within the joint limits, away from singularities,
#: with the forceps vertical and tilted up to 20 deg in any direction, and the per-cycle IK
#: tracks straight paths from here to every corner (tests/test_teleop_workspace_reach.py).
#: The former home (tip at (0.45, 0, 0.10)) stretched the elbow: about a fifth of that box
#: was out of reach.
ELFIN3_HOME = np.array([0.0, 0.0894, 1.6986, 0.0, 1.5324, 0.0])

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class ToolConfig:
    """Fixed frames on the Elfin3 flange (flange frame -> frame, URDF xyz / rpy).

    Attributes:
        tip_xyz: Forceps tip position in the flange frame (m). Default: plausible, to calibrate.
        tip_rpy: Forceps tip orientation in the flange frame (rad).
        sensor_xyz: F/T sensor measuring-frame position in the flange frame (m).
        sensor_rpy: F/T sensor measuring-frame orientation in the flange frame (rad).

    """

    tip_xyz: Vec3 = (0.0, 0.0, 0.25)
    tip_rpy: Vec3 = (0.0, 0.0, 0.0)
    sensor_xyz: Vec3 = (0.0, 0.0, 0.0)
    sensor_rpy: Vec3 = (0.0, 0.0, 0.0)


def elfin3_model(tool: ToolConfig | None = None) -> RobotModel:
    """Return the Elfin3 chain with frames ``flange``, ``ft_sensor`` and ``tool`` (forceps tip)."""
    tool = tool or ToolConfig()
    joints = [
        JointSpec(f'elfin_joint{i}', placement_xyz_rpy(xyz, rpy), -limit, limit, velocity, effort=effort)
        for i, (xyz, rpy, limit, velocity, effort) in enumerate(ELFIN3_JOINTS, start=1)
    ]
    flange = pin.SE3(np.eye(3), np.array([0.0, 0.0, FLANGE_OFFSET_Z]))
    return RobotModel(
        'elfin3',
        joints,
        flange * placement_xyz_rpy(tool.tip_xyz, tool.tip_rpy),
        frames={
            'flange': flange,
            'ft_sensor': flange * placement_xyz_rpy(tool.sensor_xyz, tool.sensor_rpy),
        },
    )
