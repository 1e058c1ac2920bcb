"""Static transform trees (``/tf_static``): collect ``TransformStamped`` entries, compose a pose.

A tree maps each child frame to ``(parent frame, [x y z qx qy qz qw])``, as the static
transform publishers latch them; a later transform of the same child replaces the earlier.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from dafoes_ros.core.kinematics.pose import as_se3

#: child frame -> (parent frame, pose 7-vector).
StaticTree = dict[str, tuple[str, list[float]]]


def add_transforms(tree: StaticTree, transforms: Iterable[Any]) -> None:
    """Add ``geometry_msgs/TransformStamped`` entries (e.g. a ``TFMessage``'s ``transforms``)."""
    for tf in transforms:
        t, q = tf.transform.translation, tf.transform.rotation
        tree[str(tf.child_frame_id)] = (str(tf.header.frame_id), [t.x, t.y, t.z, q.x, q.y, q.z, q.w])


def _ancestors(tree: StaticTree, frame: str) -> dict[str, np.ndarray]:
    """Every ancestor of ``frame`` in the static tree (itself included) -> T_ancestor_frame."""
    out = {frame: np.eye(4)}
    while frame in tree and len(out) <= len(tree):
        parent, pose = tree[frame]
        out[parent] = as_se3(pose, f'transform {parent} -> {frame}').homogeneous @ out[frame]
        frame = parent
    return out


def static_transform(tree: StaticTree, base: str, frame: str) -> np.ndarray | None:
    """4x4 pose of ``frame`` in ``base`` through a static tree (child -> (parent, pose 7-vector)),
    via their closest common ancestor; None when the two are not linked.

    Raises:
        KinematicsError: A transform on the path has a zero quaternion or is not finite.

    """
    up_frame, up_base = _ancestors(tree, frame), _ancestors(tree, base)
    common = next((a for a in up_frame if a in up_base), None)
    if common is None:
        return None
    result: np.ndarray = np.linalg.inv(up_base[common]) @ up_frame[common]
    return result
