"""The ``ft_compensation`` node and ``dafoes calibrate-ft``: calibrate, load the file, compensate."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dafoes_ros.cli.main import main as dafoes
from dafoes_ros.core.ft_compensation import CompensationConfig
from dafoes_ros.core.kinematics import ELFIN3_HOME, elfin3_model
from dafoes_ros.formats import topics
from dafoes_ros.nodes.ft_compensation import FtCompensation
from dafoes_ros.nodes.host.inprocess import InProcessHost
from dafoes_ros.nodes.host.interface import Node, NodeContext

MASS, COM = 0.45, np.array([0.0, 0.005, 0.07])
BIAS = np.array([0.3, -0.2, 1.0, 0.01, 0.02, -0.01])
GRAVITY = np.array([0.0, 0.0, -9.81])


def _reading(q: np.ndarray, contact: np.ndarray | None = None) -> np.ndarray:
    rotation = elfin3_model().fk(q, 'ft_sensor').rotation
    weight = MASS * rotation.T @ GRAVITY
    wrench = np.concatenate([weight, np.cross(COM, weight)]) + BIAS
    return wrench if contact is None else wrench + contact


class Rig(Node):
    """Publishes joints and raw wrenches; records the compensated ones."""

    NAME = 'rig'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.joints = ctx.create_publisher('sensor_msgs/msg/JointState', topics.ROBOT_JOINT_STATES)
        self.raw = ctx.create_publisher('geometry_msgs/msg/WrenchStamped', topics.FT_RAW)
        self.out: list[Any] = []
        ctx.create_subscription(
            'geometry_msgs/msg/WrenchStamped', topics.FORCE_COMPENSATED, self.out.append, 100
        )

    def send(self, q: np.ndarray, wrench: np.ndarray) -> None:
        joints = self.ctx.msg('sensor_msgs/msg/JointState', position=np.asarray(q, dtype=np.float64))
        self.joints.publish(joints)
        self.send_wrench(wrench)

    def send_wrench(self, wrench: np.ndarray) -> None:
        msg = self.ctx.msg('geometry_msgs/msg/WrenchStamped')
        w = msg.wrench
        w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z = (float(v) for v in wrench)
        self.raw.publish(msg)


def _samples_csv(path: Path, rng: np.random.Generator, n: int = 10) -> Path:
    with path.open('w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(['q1', 'q2', 'q3', 'q4', 'q5', 'q6', 'fx', 'fy', 'fz', 'tx', 'ty', 'tz'])
        for _ in range(n):
            q = ELFIN3_HOME + rng.uniform(-1.0, 1.0, 6)
            writer.writerow([*q, *(_reading(q) + rng.normal(0, 1e-3, 6))])
    return path


def test_calibrate_then_compensate_with_the_written_file(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    rng = np.random.default_rng(0)
    out = tmp_path / 'ft_calibration.yaml'
    assert (
        dafoes(
            ['calibrate-ft', '--samples', str(_samples_csv(tmp_path / 'poses.csv', rng)), '--out', str(out)]
        )
        == 0
    )
    assert 'mass 0.45' in capsys.readouterr().out
    host = InProcessHost(param_files=['config/ft_compensation.yaml', out])
    node = host.add_node(FtCompensation)
    rig = host.add_node(Rig)
    assert node.config.load.mass == pytest.approx(MASS, rel=1e-3)
    for _ in range(20):
        q = ELFIN3_HOME + rng.uniform(-1.0, 1.0, 6)
        rig.send(q, _reading(q))
        host.run_for(0.005)
    forces = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for m in rig.out])
    assert len(forces) == 20
    assert np.linalg.norm(forces, axis=1).max() < 0.01
    assert rig.out[-1].header.frame_id == 'forceps_tip'
    # A 2 N push along the tip z axis reads 2 N on the tip z axis.
    q = ELFIN3_HOME
    push_tip = np.array([0.0, 0.0, 2.0])
    sensor, tip = node.robot.fk(q, 'ft_sensor'), node.robot.fk(q)
    force_s = sensor.rotation.T @ tip.rotation @ push_tip
    lever = sensor.actInv(tip).translation
    rig.send(q, _reading(q, np.concatenate([force_s, np.cross(lever, force_s)])))
    host.run_for(0.005)
    f = rig.out[-1].wrench.force
    assert [f.x, f.y, f.z] == pytest.approx(push_tip, abs=0.01)


def test_missing_or_stale_joints_publish_nothing() -> None:
    host = InProcessHost()
    node = host.add_node(FtCompensation, parameters={'topics.joints_timeout_s': 0.05})
    rig = host.add_node(Rig)
    rig.send_wrench(np.zeros(6))
    host.run_for(0.01)
    assert node.counts['no_joints'] == 1
    rig.send(ELFIN3_HOME, np.zeros(6))
    host.run_for(0.1)
    rig.send_wrench(np.zeros(6))
    host.run_for(0.01)
    assert node.counts['stale_joints'] == 1
    assert len(rig.out) == 1
    assert node.config == CompensationConfig()


def test_calibrate_ft_reports_bad_files(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / 'bad.csv'
    bad.write_text('q1,q2,q3,q4,q5,q6,fx,fy,fz,tx,ty,tz\n0,0,0,0,0,0,1,2,x,0,0,0\n')
    assert dafoes(['calibrate-ft', '--samples', str(bad)]) == 1
    assert 'bad.csv: line 2' in capsys.readouterr().err
    assert dafoes(['calibrate-ft', '--samples', str(tmp_path / 'none.csv')]) == 1
    assert 'none.csv: cannot read' in capsys.readouterr().err


def test_calibrate_ft_on_the_simulated_sensor(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert (
        dafoes(['calibrate-ft', '--simulate', '8', '--sim-mass', '0.5', '--out', str(tmp_path / 'c.yaml')])
        == 0
    )
    text = capsys.readouterr().out
    assert 'mass 0.5' in text and 'error 0.0' in text
