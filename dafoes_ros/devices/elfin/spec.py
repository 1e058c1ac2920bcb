"""The Elfin3's joint table, declared once, from the vendor's ``elfin_description`` URDF (HARDWARE.md).

The kinematic model (:mod:`dafoes_ros.core.kinematics.elfin3`), the client's target check and
the simulated controller all read their joint names, limits and velocity limits from here.
"""

from __future__ import annotations

Vec3 = tuple[float, float, float]

#: (origin xyz (m), origin rpy (rad), limit (+- rad), max velocity (rad/s), effort (N m)) per joint.
ELFIN3_JOINTS: tuple[tuple[Vec3, Vec3, float, float, float], ...] = (
    ((0.0, 0.0, 0.1925), (0.0, 0.0, 0.0), 3.14, 1.57, 104.0),
    ((0.0, 0.0, 0.0), (1.5708, 0.0, 0.0), 2.35, 1.27, 104.0),
    ((0.0, 0.266, 0.0), (3.1416, 0.0, 1.5708), 2.61, 1.57, 69.0),
    ((0.0, 0.0, 0.0), (1.5708, 0.0, 1.5708), 3.14, 1.57, 69.0),
    ((0.0, 0.0, 0.324), (-1.5708, 0.0, 0.0), 2.56, 1.57, 34.0),
    ((0.0, 0.0, 0.0), (1.5708, 0.0, 0.0), 3.14, 1.57, 34.0),
)
#: Joint 6 -> flange (m).
FLANGE_OFFSET_Z = 0.155
#: Joint names of the vendor's elfin3 URDF.
JOINT_NAMES = tuple(f'elfin_joint{i}' for i in range(1, len(ELFIN3_JOINTS) + 1))
#: Symmetric joint limits (rad).
JOINT_LIMITS_RAD = tuple(joint[2] for joint in ELFIN3_JOINTS)
#: Joint velocity limits (rad/s).
MAX_VELOCITY_RAD_S = tuple(joint[3] for joint in ELFIN3_JOINTS)
