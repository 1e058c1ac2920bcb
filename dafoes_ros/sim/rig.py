"""The simulated rig: the real nodes, the simulated device peers, the phantom, one clock.

One clip, on the in-process host::

    scripted operator -> SimulatedTouchX -TCP-> touch_x_bridge -> teleop (its servo loop)
        -TCP-> elfin_sim (stepped) -> RigPlant: arm joints -> forceps tip -> contact force
        -> SteppedFtBox (sensor frame: contact + tool weight + bias + noise) -TCP-> ft_sensor
        -> ft_compensation -> recorder;   RigPlant -> RenderedCamera -> camera -> recorder

The plant reads the arm's joints from the simulated controller (the physical coupling),
computes the contact (:mod:`dafoes_ros.sim.physics`) and the wrench the sensor feels, and
keeps the true force at the tip (the ground truth the recorded label should match).

With ``feedback`` (:class:`FeedbackOptions`, off by default) the haptic loop is closed too:
``force_estimator`` (the checkpoint, ``feedback_enabled``) -> ``/haptic/force_feedback`` ->
``touch_x_bridge`` -TCP-> the simulated Touch X, whose rendered force pushes the stylus
through the operator's hand model (:mod:`dafoes_ros.devices.touch_x.hand`). The estimator reads
the rig state, and the bridge the force to render, through a
:class:`~dafoes_ros.sim.delays.DelayLine` each (the modelled DDS and link delays,
:class:`~dafoes_ros.sim.delays.LoopDelays`); the first can stop the estimator's input (a lost
input). :mod:`dafoes_ros.sim.haptic_loop` measures the loop.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from dafoes_ros.core.ft_compensation import ToolLoad
from dafoes_ros.core.haptic_feedback import HapticFeedbackConfig
from dafoes_ros.core.kinematics import TOOL_FRAME, elfin3_model
from dafoes_ros.devices.camera.client import CameraIntrinsics, Image
from dafoes_ros.devices.elfin.sim import ElfinSimController
from dafoes_ros.devices.sri_ft.sim import FtSimConfig
from dafoes_ros.devices.touch_x.hand import HandConfig
from dafoes_ros.devices.touch_x.motion import HapticSample, Waypoint, WaypointMotion
from dafoes_ros.formats import topics
from dafoes_ros.nodes.camera import Camera
from dafoes_ros.nodes.ft_compensation import FtCompensation
from dafoes_ros.nodes.ft_sensor import FtSensor
from dafoes_ros.nodes.host.inprocess import DEFAULT_START_NS, InProcessHost
from dafoes_ros.nodes.host.interface import Node, NodeContext
from dafoes_ros.nodes.recorder import TOPIC_TYPES, RecorderNode
from dafoes_ros.nodes.teleop_graph import simulated_teleop
from dafoes_ros.nodes.touch_x_sim import RenderedSample
from dafoes_ros.sim.contact_law import describe, normal_force_law, phantom_model
from dafoes_ros.sim.delays import DelayLine, LoopDelays
from dafoes_ros.sim.looks import domain
from dafoes_ros.sim.operator import OperatorScript, TeleopFrame, plan_session
from dafoes_ros.sim.physics import ContactSimulator, ContactState, NormalForceLaw, SimError
from dafoes_ros.sim.render import Renderer
from dafoes_ros.sim.scene import PhantomScene, SceneConfig, session_metadata
from dafoes_ros.sim.stepped_ft import SteppedFtBox
from dafoes_ros.sim.tool_model import IdentifiedTool, ToolTruth, identify

#: Rotation of the Touch X frame (y up, z towards the operator) into the robot base frame.
LEADER_TO_FOLLOWER_RPY = (np.pi / 2, 0.0, 0.0)
#: Teleop scale of the simulated rig (the teleop default).
TELEOP_SCALE = 0.5
#: Wall-clock reply and stall timeouts of the device clients (s). The simulated peers answer
#: from threads; on a loaded machine a thread can wait longer than the real devices' 0.1 s,
#: which is no fault of the simulated device, so the simulated rig allows this much.
WALL_TIMEOUT_S = 2.0
#: Teleop counters that mean a clip left its script (force stop, lost leader, refusals).
SCRIPT_FAULTS = ('force_stop', 'force_invalid', 'leader_lost', 'driver_refused', 'joints_invalid')
#: Topics the simulated rig records: the converter's five (the camera pose on ``/tf_static``)
#: plus the raw wrench and joints.
RECORDED_TOPICS = (
    topics.RIG_STATE,
    topics.FORCE_COMPENSATED,
    topics.CAMERA_IMAGE,
    topics.CAMERA_INFO,
    topics.TF_STATIC,
    topics.FT_RAW,
    topics.ROBOT_JOINT_STATES,
)
#: What a feedback session records in addition: the estimate and the force sent to the device.
FEEDBACK_TOPICS = (topics.FORCE_ESTIMATED, topics.HAPTIC_FEEDBACK)
#: The rig state as the estimator receives it, through a delay line.
ESTIMATOR_STATE_TOPIC = '/sim/estimator/rig_state'
#: The force to render as the estimator publishes it, before its delay line to the bridge.
ESTIMATOR_FEEDBACK_TOPIC = '/sim/estimator/force_feedback'


@dataclass(frozen=True)
class FeedbackOptions:
    """A feedback session: the estimator's checkpoint, the operator's hand, delays, a fault to inject.

    Attributes:
        checkpoint: The ``force_estimator`` checkpoint.
        hand: The hand model (``enabled`` is forced on).
        delays: The modelled encoder, DDS and Touch X link delays.
        passivity: The simulated Touch X runs the passivity controller on the rendered force.
        estimator_parameters: Overrides of ``force_estimator`` parameters (``feedback.scale``, ...).
        estimates_until_s: Clip time (s) at which the estimator stops receiving the rig state
            (None: never), to check that the rendered force then falls to zero.

    """

    checkpoint: Path
    hand: HandConfig = field(default_factory=lambda: HandConfig(enabled=True))
    delays: LoopDelays = field(default_factory=LoopDelays)
    passivity: bool = True
    estimator_parameters: dict[str, Any] = field(default_factory=dict)
    estimates_until_s: float | None = None


@dataclass
class FeedbackRecord:
    """What a feedback session adds to its :class:`Clip`."""

    #: Every step of the simulated Touch X: host time, rendered force, hand deflection.
    rendered: list[RenderedSample]
    #: The estimator's counters and its feedback's limit counters.
    estimator_counts: dict[str, int]
    feedback_counts: dict[str, int]
    #: The parameters the estimator ran with (the wiring and the overrides).
    estimator_parameters: dict[str, Any]
    #: Host time at which the estimator input was cut (None: never).
    cut_ns: int | None = None
    #: Every estimate: host time (ns) and force (N, tip frame).
    estimated: list[tuple[int, float, float, float]] = field(default_factory=list)


class EstimateLog(Node):
    """Keeps every estimate of ``/force/estimated``: host time of arrival and force (N, tip frame)."""

    NAME = 'sim_estimate_log'

    def __init__(self, ctx: NodeContext) -> None:
        super().__init__(ctx)
        self.estimates: list[tuple[int, float, float, float]] = []
        ctx.create_subscription('geometry_msgs/msg/WrenchStamped', topics.FORCE_ESTIMATED, self._on_estimate)

    def _on_estimate(self, msg: Any) -> None:
        f = msg.wrench.force
        self.estimates.append((self.ctx.now_ns(), float(f.x), float(f.y), float(f.z)))


def estimator_parameters(options: FeedbackOptions) -> dict[str, Any]:
    """``force_estimator`` parameters of a feedback session.

    ``encoder: inline`` (encode frames synchronously on the simulated clock: deterministic) is
    passed only when the node declares an ``encoder`` parameter.
    """
    from dafoes_ros.nodes.force_estimator import ForceEstimatorConfig

    params: dict[str, Any] = {
        'checkpoint': str(options.checkpoint),
        'device': 'cpu',
        'feedback_enabled': True,
        'feedback.leader_to_follower_rpy': list(LEADER_TO_FOLLOWER_RPY),
        'topics.state': ESTIMATOR_STATE_TOPIC,
        'topics.feedback': ESTIMATOR_FEEDBACK_TOPIC,
        'encoder_latency_ms': options.delays.encoder_ms,
    }
    if 'encoder' in {f.name for f in dataclasses.fields(ForceEstimatorConfig)}:
        params['encoder'] = 'inline'
    return {**params, **options.estimator_parameters}


def _operator_parameters(options: FeedbackOptions) -> dict[str, Any]:
    hand = {f'hand.{k}': v for k, v in {**dataclasses.asdict(options.hand), 'enabled': True}.items()}
    # the device clamps to the feedback's own limit: its passivity damper adds to the command
    limit = options.estimator_parameters.get('feedback.max_force_n', HapticFeedbackConfig.max_force_n)
    return {**hand, 'sender.passivity': options.passivity, 'sender.max_force_n': limit}


#: Where the rig camera aims (base frame, m): the top centre of a single layer at position 3, as
#: placed without error. The camera is fixed to the table: a block's placement shows in the image.
CAMERA_TARGET = tuple(float(v) for v in PhantomScene().config(3).geometry.centre)


def tool_truth(scene: SceneConfig) -> ToolTruth:
    """The simulated tool of ``scene``'s sensor section."""
    s = scene.sensor
    load = ToolLoad(s.tool_mass_kg, s.tool_com_m, s.force_bias_n, s.torque_bias_nm)
    return ToolTruth(load, s.cable_force_n, s.attenuation)


def compensation_tool(scene: SceneConfig, seed: int, home_rotation: np.ndarray) -> IdentifiedTool:
    """The load and ``s`` that ``ft_compensation`` runs with: identified by a simulated calibration of
    the clip's sensor (``sensor.identify``), or the exact simulated ones (rigid load, no cable)."""
    s, truth = scene.sensor, tool_truth(scene)
    if not s.identify:
        return IdentifiedTool(truth.load, truth.attenuation, 0.0, 0.0)
    bias = np.array([*s.force_bias_n, *s.torque_bias_nm])
    noise = np.array([s.force_noise_n] * 3 + [s.torque_noise_nm] * 3)
    return identify(truth, bias, noise, home_rotation, np.random.default_rng([seed, CALIBRATION_STREAM]))


#: Seed stream of a clip's calibration.
CALIBRATION_STREAM = 13


class RigPlant:
    """The physical world of one clip: arm pose -> contact -> sensor wrench and camera image.

    The phantom sits at ``position`` with the clip's placement error (``scene.phantom.placement``).
    Its normal force follows the scene's ``contact.law`` (:mod:`dafoes_ros.sim.contact_law`), unless
    ``law`` replaces it (:data:`~dafoes_ros.sim.physics.NormalForceLaw`).
    """

    def __init__(
        self,
        scene: SceneConfig,
        position: int,
        controller: ElfinSimController,
        seed: int,
        *,
        law: NormalForceLaw | None = None,
    ) -> None:
        self.scene = scene
        self.controller = controller
        self.robot = elfin3_model()
        self.placement = scene.phantom.placement(seed)
        self.model = phantom_model(scene.phantom.config(position, self.placement))
        chosen = law or normal_force_law(self.model, scene.contact.law)
        self.contact = ContactSimulator(self.model, law=chosen)
        #: What ``sim.yaml`` records of the normal-force law (a given ``law`` is the caller's).
        self.law_info = describe(self.model, scene.contact.law) if law is None else {'law': 'given'}
        self.tool = tool_truth(scene)
        self.applied = np.zeros(6)
        #: Simulated time between two :meth:`update` calls (s; the rig's F/T period once stepping).
        self.step_s = 0.0
        self.sensor_rotation = np.eye(3)
        self.tip_position = np.zeros(3)
        self.tip_rotation = np.eye(3)
        cam = scene.camera
        self.renderer = Renderer(
            self.model.config.geometry,
            domain(cam.domain),
            base_material=scene.phantom.base_material,
            top_material=scene.phantom.top_material,
            colour=scene.phantom.colour,
            width=cam.width,
            height=cam.height,
            seed=seed,
            look_at=CAMERA_TARGET,  # type: ignore[arg-type]
        )
        #: Ground truth per plant step: stamp (ns), depth (m), contact force in the tip frame (N).
        self.truth: list[tuple[int, float, float, float, float]] = []
        self.update()

    def update(self, stamp_ns: int | None = None) -> ContactState:
        """Advance the contact from the arm's current joints; refresh the sensor's load."""
        q = np.array(self.controller.joints_rad())
        tip = self.robot.fk(q, TOOL_FRAME)
        sensor = self.robot.fk(q, 'ft_sensor')
        self.tip_position, self.tip_rotation = tip.translation.copy(), tip.rotation.copy()
        self.sensor_rotation = sensor.rotation.copy()
        state = self.contact.step(self.tip_position, self.step_s)
        lever = sensor.rotation.T @ (self.tip_position - sensor.translation)
        self.applied = self.tool.wrench(sensor.rotation, state.force, lever)
        if stamp_ns is not None:
            tip_force = self.tip_rotation.T @ state.force
            self.truth.append((stamp_ns, state.depth, *(float(f) for f in tip_force)))  # type: ignore[arg-type]
        return state

    def render(self) -> Image:
        """The camera frame of the current state."""
        return self.renderer.render(self.contact.state, self.tip_position, self.tip_rotation)

    def t_base_camera(self) -> np.ndarray:
        """The renderer's camera pose in the robot base frame (4x4, optical frame)."""
        c = self.renderer.camera
        t = np.eye(4)
        t[:3, :3], t[:3, 3] = c.rotation, c.position
        return t

    def intrinsics(self) -> CameraIntrinsics:
        """The renderer's pinhole intrinsics (no distortion)."""
        c = self.renderer.camera
        return CameraIntrinsics(c.width, c.height, c.fx, c.fy, c.cx, c.cy)


class RenderedCamera:
    """A camera frame source (the ``FrameSource`` interface) that renders the plant."""

    def __init__(self, plant: RigPlant) -> None:
        self.plant = plant
        self.label = f'simulated rig camera ({plant.scene.camera.domain})'

    def open(self) -> None:
        """Nothing to open."""

    def close(self) -> None:
        """Nothing to release."""

    def read(self) -> Image | None:
        """Render the current state."""
        return self.plant.render()

    def device_intrinsics(self) -> CameraIntrinsics | None:
        """The renderer's intrinsics (published in CameraInfo)."""
        return self.plant.intrinsics()


@dataclass
class Clip:
    """What simulating one clip produced."""

    bag: Path
    position: int
    script: OperatorScript
    plant: RigPlant
    recorded: dict[str, int]
    wall_s: float
    stats: dict[str, dict[str, int]] = field(default_factory=dict)
    #: The teleop core's counters (clamps, ``force_stop``, ``leader_lost``, ...).
    teleop_counts: dict[str, int] = field(default_factory=dict)
    #: A feedback session's records (None without feedback).
    feedback: FeedbackRecord | None = None
    #: The load and ``s`` compensation ran with (None: not simulated yet).
    compensation: IdentifiedTool | None = None

    def faults(self) -> dict[str, int]:
        """Teleop counters that mean the clip did not follow its script."""
        return {k: v for k, v in self.teleop_counts.items() if k in SCRIPT_FAULTS and v}

    def truth_array(self) -> np.ndarray:
        """Ground truth as N x 5: stamp (ns), depth (m), fx fy fz (N, tip frame)."""
        return np.array(self.plant.truth, dtype=np.float64).reshape(-1, 5)


def _recorder_parameters(
    out_dir: Path, name: str, session: dict[str, str], recorded: tuple[str, ...] = RECORDED_TOPICS
) -> dict[str, Any]:
    return {
        'output_dir': str(out_dir),
        'bag_name': name,
        'topics': list(recorded),
        'types': [TOPIC_TYPES[t] for t in recorded],
        **{f'session.{k}': v for k, v in session.items()},
    }


def simulate_clip(
    scene: SceneConfig,
    index: int,
    out_dir: Path,
    *,
    name: str | None = None,
    start_ns: int = DEFAULT_START_NS,
    feedback: FeedbackOptions | None = None,
) -> Clip:
    """Simulate and record clip ``index`` of ``scene`` as a bag in ``out_dir``.

    The clip uses seed ``scene.seed + index`` and phantom position
    ``scene.phantom.positions[index % len(positions)]``. With ``feedback`` the haptic loop is
    closed (see the module docstring) and the bag also records :data:`FEEDBACK_TOPICS`.
    """
    seed = scene.seed + index
    position = scene.phantom.positions[index % len(scene.phantom.positions)]
    clip_id = name or f'sim{seed:04d}'
    params_dir = tempfile.TemporaryDirectory(prefix='dafoes_sim_')
    host = InProcessHost(start_ns=start_ns, param_files=[_wall_timeouts_file(Path(params_dir.name))])
    wall = time.perf_counter()
    teleop_params = {
        'mapping.leader_to_follower_rpy': list(LEADER_TO_FOLLOWER_RPY),
        'mapping.scale': TELEOP_SCALE,
    }
    sensor = scene.sensor
    box = SteppedFtBox(
        FtSimConfig(
            bias=(*sensor.force_bias_n, *sensor.torque_bias_nm),
            force_noise_std=sensor.force_noise_n,
            torque_noise_std=sensor.torque_noise_nm,
            seed=seed,
        ),
        drift_per_sqrt_s=[sensor.force_drift_n_sqrt_s] * 3 + [sensor.torque_drift_nm_sqrt_s] * 3,
    )
    box_port = box.start()
    graph = None
    record: FeedbackRecord | None = None
    recorded = RECORDED_TOPICS + (FEEDBACK_TOPICS if feedback else ())
    try:
        recorder = host.add_node(
            RecorderNode,
            parameters=_recorder_parameters(
                out_dir, clip_id, session_metadata(scene, position, clip_id), recorded
            ),
        )
        # A placeholder motion until the plant exists: the script needs the engaged tip pose.
        graph = simulated_teleop(
            host,
            WaypointMotion([Waypoint(0.0, HapticSample())]),
            teleop_parameters=teleop_params,
            operator_parameters=_operator_parameters(feedback) if feedback else None,
            require_force=True,
        )
        plant = RigPlant(scene, position, graph.robot.controller, seed)
        script = plan_session(
            scene.operator,
            plant.model,
            TeleopFrame(
                plant.tip_position, plant.tip_rotation, TELEOP_SCALE, _rpy_matrix(LEADER_TO_FOLLOWER_RPY)
            ),
            np.random.default_rng(seed),
        )
        graph.leader.set_motion(script.motion)
        box.source = lambda _t: plant.applied.tolist()
        period = 1.0 / box.sample_rate_hz
        plant.step_s = period
        tool = compensation_tool(scene, seed, plant.sensor_rotation)

        def step_plant() -> None:
            plant.update(host.now_ns)
            box.step(period)

        graph.robot.ctx.create_timer(period, step_plant)
        host.add_node(
            FtSensor,
            parameters={
                'sensor.host': '127.0.0.1',
                'sensor.port': box_port,
                'sensor.reply_timeout_s': WALL_TIMEOUT_S,
                'sensor.stall_timeout_s': WALL_TIMEOUT_S,
            },
        )
        host.add_node(
            FtCompensation,
            parameters={
                'attenuation': tool.attenuation,
                'load.mass': tool.load.mass,
                'load.com': list(tool.load.com),
                'load.force_bias': list(tool.load.force_bias),
                'load.torque_bias': list(tool.load.torque_bias),
            },
        )
        camera = host.add_node(Camera, parameters=_camera_parameters(scene, plant))
        camera.client.source = RenderedCamera(plant)
        estimator = None
        if feedback is not None:
            from dafoes_ros.nodes.force_estimator import ForceEstimator

            delays = feedback.delays
            gate = _delay_line(host, 'rig_state', topics.RIG_STATE, ESTIMATOR_STATE_TOPIC, delays.dds_ms)
            _delay_line(
                host, 'force_feedback', ESTIMATOR_FEEDBACK_TOPIC, topics.HAPTIC_FEEDBACK,
                delays.feedback_hop_ms, 'geometry_msgs/msg/WrenchStamped',
            )  # fmt: skip
            if feedback.estimates_until_s is not None:
                gate.until_ns = host.now_ns + round(feedback.estimates_until_s * 1e9)
            params = estimator_parameters(feedback)
            estimator = host.add_node(ForceEstimator, parameters=params)
            log = host.add_node(EstimateLog)
            cut = gate.until_ns or None
            record = FeedbackRecord(graph.operator.rendered, {}, {}, params, cut, log.estimates)
        if not box.wait_streaming(WALL_TIMEOUT_S):
            raise SimError(f'simulated SRI box: ft_sensor did not start the stream within {WALL_TIMEOUT_S} s')
        host.run_for(scene.operator.duration_s)
        stats = host.stats()
        teleop_counts = {k: int(v) for k, v in graph.teleop.controller.counts.items()}
        if record is not None and estimator is not None:
            record.estimator_counts = {k: int(v) for k, v in estimator.counts.items()}
            record.feedback_counts = {k: int(v) for k, v in estimator.feedback.counts.items()}
    finally:
        if graph is not None:
            graph.close()
        host.shutdown()
        box.stop()
        params_dir.cleanup()
    wall_s = time.perf_counter() - wall
    return Clip(
        recorder.bag_path, position, script, plant, recorder.counts(), wall_s, stats, teleop_counts, record,
        tool,
    )


def _delay_line(
    host: InProcessHost,
    name: str,
    source: str,
    target: str,
    delay_ms: float,
    msg_type: str = 'dafoes_msgs/msg/RigState',
) -> DelayLine:
    params = {'msg_type': msg_type, 'source': source, 'target': target, 'delay_ms': delay_ms}
    return host.add_node(DelayLine, name=f'sim_delay_{name}', parameters=params)


def _wall_timeouts_file(folder: Path) -> Path:
    """A parameter file lengthening the Elfin3's wall-clock reply timeouts (see :data:`WALL_TIMEOUT_S`)."""
    path = folder / 'sim_rig.yaml'
    path.write_text(
        f'teleop:\n  ros__parameters:\n    elfin:\n      reply_timeout_s: {WALL_TIMEOUT_S}\n'
        f'    loop:\n      exchange_timeout_s: {WALL_TIMEOUT_S}\n'
    )
    return path


def _camera_parameters(scene: SceneConfig, plant: RigPlant) -> dict[str, Any]:
    i = plant.intrinsics()
    return {
        'camera.source': 'sim',
        'camera.width': i.width,
        'camera.height': i.height,
        'camera.fps': scene.camera.fps,
        'camera.fx': i.fx,
        'camera.fy': i.fy,
        'camera.cx': i.cx,
        'camera.cy': i.cy,
        'extrinsics.T_base_camera': [float(v) for v in plant.t_base_camera().reshape(-1)],
    }


def _rpy_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    """Fixed-axis roll, pitch, yaw as the teleop mapping reads them (``Rz Ry Rx``)."""
    matrix: np.ndarray = Rotation.from_euler('xyz', rpy).as_matrix()
    return matrix


#: Files the simulated rig adds to a converted scene folder.
TRUTH_FILE = 'sim_truth.csv'
SIM_FILE = 'sim.yaml'


def write_ground_truth(clip: Clip, scene: SceneConfig, scene_dir: Path) -> None:
    """Add the ground truth to a scene folder: ``sim_truth.csv`` (stamp, depth, true tip force)
    and ``sim.yaml`` (the scene, the camera pose in the robot base frame, the actions)."""
    truth = clip.truth_array()
    lines = ['timestamp_ns,depth_m,fx,fy,fz']
    lines += [f'{int(row[0])},{row[1]:.9g},{row[2]:.9g},{row[3]:.9g},{row[4]:.9g}' for row in truth]
    (scene_dir / TRUTH_FILE).write_text('\n'.join(lines) + '\n', encoding='utf-8')
    camera = clip.plant.renderer.camera
    quat = Rotation.from_matrix(camera.rotation).as_quat()
    info = {
        'scene': dataclasses.asdict(scene),
        'position': clip.position,
        'placement_m': [float(v) for v in clip.plant.placement],
        'surface_z_m': float(clip.plant.model.config.geometry.top_centre[2]),
        'contact_law': clip.plant.law_info,
        'compensation': _compensation_info(clip),
        'camera_in_base': {
            'frame': 'camera optical frame (x right, y down, z forward) in elfin_base_link',
            'position': [float(v) for v in camera.position],
            'orientation_xyzw': [float(v) for v in quat],
        },
        'actions': [
            {**dataclasses.asdict(a), 'point': [float(v) for v in a.point]} for a in clip.script.actions
        ],
        'teleop_counts': clip.teleop_counts,
        'wall_s': round(clip.wall_s, 3),
    }
    (scene_dir / SIM_FILE).write_text(yaml.safe_dump(_plain(info), sort_keys=False), encoding='utf-8')


def _compensation_info(clip: Clip) -> dict[str, Any]:
    """The tool as simulated and as compensation knew it (identified or exact)."""
    truth, used = clip.plant.tool, clip.compensation
    true = {**dataclasses.asdict(truth.load), 'cable_force_n': list(truth.cable_force_n),
            'attenuation': truth.attenuation}
    info: dict[str, Any] = {'true': true}
    if used is not None:
        info['used'] = {**dataclasses.asdict(used.load), 'attenuation': used.attenuation,
                        'fit_force_rms_n': used.force_rms, 'fit_torque_rms_nm': used.torque_rms}
    return info


def _plain(value: Any) -> Any:
    """Tuples -> lists and NumPy scalars -> Python numbers, for ``yaml.safe_dump``."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
