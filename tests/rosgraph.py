"""Run this package's nodes as real ROS 2 processes over Fast DDS on localhost.

Test and benchmark support for the graph over DDS. It needs the ROS environment that
``make ros-env`` builds: the ``ros-jazzy-*`` wheels in the running virtual environment,
``dafoes_msgs`` and ``dafoes_ros`` built by colcon into ``install/``, and the test-only
``tf2_msgs`` underlay in ``build/test_support/install``. Processes get the environment of
``install/setup.sh`` (sourced in a shell, as a user would), a private ``ROS_DOMAIN_ID`` and
localhost-only discovery, and are started as ``ros2 run`` would start them: the executables
colcon installed in ``install/dafoes_ros/lib/dafoes_ros``.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / 'install'
TEST_UNDERLAY = ROOT / 'build' / 'test_support' / 'install'
EXECUTABLES = INSTALL / 'dafoes_ros' / 'lib' / 'dafoes_ros'
CONFIG = ROOT / 'config'

#: What a node logs at shutdown: ``published: /topic=N /other=M`` (see the rclpy host).
PUBLISHED = re.compile(r'published: (.*)$')


def missing_environment() -> str | None:
    """Why the ROS environment is not usable here, or None when it is."""
    try:
        import rclpy  # noqa: F401
    except ImportError:
        return 'rclpy is not installed in this environment (run `make ros-env`)'
    for path in (INSTALL / 'setup.sh', TEST_UNDERLAY / 'setup.sh', EXECUTABLES / 'teleop'):
        if not path.exists():
            return f'{path.relative_to(ROOT)} is missing (run `make ros-env`)'
    return None


def ros_environment(domain_id: int) -> dict[str, str]:
    """The environment of a shell that sourced the test underlay and ``install/setup.sh``."""
    script = f'. "{TEST_UNDERLAY}/setup.sh" && . "{INSTALL}/setup.sh" && env -0'
    out = subprocess.run(
        ['sh', '-c', script], check=True, capture_output=True, cwd=ROOT, env=os.environ.copy()
    )
    env = dict(item.split('=', 1) for item in out.stdout.decode().split('\0') if '=' in item)
    env.update(
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        RCUTILS_COLORIZED_OUTPUT='0',
        RCUTILS_CONSOLE_OUTPUT_FORMAT='[{severity}] [{time}] [{name}]: {message}',
        PYTHONUNBUFFERED='1',
        FASTRTPS_DEFAULT_PROFILES_FILE=str(CONFIG / 'fastdds.xml'),  # as launch/teleop.launch.py
        PATH=f'{Path(sys.executable).parent}:{env.get("PATH", "")}',
    )
    return env


def free_domain_id() -> int:
    """A ROS domain for this run: distinct per process, inside the localhost-safe range 1-101."""
    return 1 + (os.getpid() + time.monotonic_ns() // 1_000_000) % 100


@dataclass
class Process:
    """One started node process and the file its output goes to."""

    name: str
    popen: subprocess.Popen[bytes]
    log: Path

    def text(self) -> str:
        """Everything the process printed so far."""
        return self.log.read_text(errors='replace')

    def published(self) -> dict[str, int]:
        """Messages per topic that its nodes logged at shutdown (summed over nodes)."""
        counts: dict[str, int] = {}
        for line in self.text().splitlines():
            match = PUBLISHED.search(line)
            if match is None:
                continue
            for item in match.group(1).split():
                topic, _, n = item.rpartition('=')
                if topic:
                    counts[topic] = counts.get(topic, 0) + int(n)
        return counts


@dataclass
class Graph:
    """Processes started on one domain; stopped in the reverse order of their start."""

    workdir: Path
    domain_id: int = field(default_factory=free_domain_id)
    processes: list[Process] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.env = ros_environment(self.domain_id)
        self.workdir.mkdir(parents=True, exist_ok=True)

    def start(self, name: str, executable: str, *args: str, params: Sequence[Path] = ()) -> Process:
        """Start ``executable`` (installed, or a ``.py`` script): ``args``, a ``--params-file`` per file."""
        ros_args = ['--ros-args', *(a for p in params for a in ('--params-file', str(p)))] if params else []
        program = (
            [sys.executable, executable] if executable.endswith('.py') else [str(EXECUTABLES / executable)]
        )
        log = self.workdir / f'{name}.log'
        with log.open('wb') as out:
            popen = subprocess.Popen(
                [*program, *args, *ros_args],
                cwd=self.workdir,
                env=self.env,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        process = Process(name, popen, log)
        self.processes.append(process)
        return process

    def dead(self) -> list[str]:
        """Names and exit statuses of the processes that ended on their own."""
        return [f'{p.name} (exit {p.popen.returncode})' for p in self.processes if p.popen.poll() is not None]

    def stop(self, process: Process, timeout_s: float = 10.0) -> int | None:
        """SIGINT ``process`` (Ctrl-C in ``ros2 launch``); its exit status, None if it hung (killed)."""
        if process.popen.poll() is None:
            process.popen.send_signal(signal.SIGINT)
        try:
            return process.popen.wait(timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(process.popen.pid, signal.SIGKILL)
            process.popen.wait()
            return None

    def stop_all(self) -> dict[str, int | None]:
        """Stop every process still running, last started first; exit status per name."""
        return {p.name: self.stop(p) for p in reversed(self.processes)}

    def __enter__(self) -> Graph:
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.processes:
            if p.popen.poll() is None:
                os.killpg(p.popen.pid, signal.SIGKILL)
                p.popen.wait()


def wait_for(condition: Callable[[], bool], timeout_s: float, period_s: float = 0.1) -> bool:
    """Poll ``condition()`` until it is true or ``timeout_s`` passes; return its last value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(period_s)
    return bool(condition())


#: The rig's nodes in the order they start, and the simulated device peers.
RIG_NODES = ('touch_x_bridge', 'forceps_bridge', 'ft_sensor', 'ft_compensation', 'teleop')
PEER_NODES = ('elfin_sim', 'ft_sim', 'touch_x_sim', 'forceps_sim')
#: Camera pose of the simulated graph: 0.35 m above the home tip, looking down (published on /tf_static).
SIM_CAMERA_EXTRINSICS = {'xyz': [0.30, 0.0, 0.39], 'quaternion_xyzw': [1.0, 0.0, 0.0, 0.0]}

Layout = str  # 'composed' (one process for the rig, one for the peers) or 'separate'


def node_params(name: str, overlay: Path | None) -> list[Path]:
    """Parameter files of node ``name`` in the simulated graph: its own, the sim file, the overlay."""
    files = [CONFIG / f'{name}.yaml', CONFIG / 'sim.yaml']
    return [f for f in files if f.exists()] + ([overlay] if overlay is not None else [])


def write_overlay(path: Path, sections: dict[str, dict[str, object]]) -> Path:
    """Write a ROS 2 parameters file with one ``<node>: ros__parameters:`` section per entry."""
    import yaml

    path.write_text(yaml.safe_dump({node: {'ros__parameters': p} for node, p in sections.items()}))
    return path


def start_group(
    graph: Graph,
    label: str,
    names: Sequence[str],
    layout: Layout,
    overlay: Path | None,
    *,
    realtime_priority: int = 0,
    nice: int = 0,
    executor: str | None = None,
) -> list[Process]:
    """Start ``names`` as one ``compose`` process (``composed``) or one process each (``separate``).

    ``realtime_priority`` > 0: the composed process asks for ``SCHED_FIFO`` (as the launch's
    ``realtime_priority`` argument does). ``executor`` (``single``/``events``): each separate
    node runs through ``compose`` with that executor instead of its own executable.
    """
    if layout == 'composed' and len(names) > 1:
        # Every node's own file first, then what overrides them all: the sim file, the overlay.
        own = [CONFIG / f'{n}.yaml' for n in names if (CONFIG / f'{n}.yaml').exists()]
        params = own + [p for p in node_params(names[0], overlay) if p.name != f'{names[0]}.yaml']
        priority = ['--realtime-priority', str(realtime_priority)] if realtime_priority else []
        niced = ['--nice', str(nice)] if nice else []
        return [graph.start(label, 'compose', *names, *priority, *niced, params=params)]
    if executor is not None:
        return [
            graph.start(n, 'compose', n, '--executor', executor, params=node_params(n, overlay))
            for n in names
        ]
    return [graph.start(n, n, params=node_params(n, overlay)) for n in names]


#: Niceness of the rig and of each simulated peer process (teleop.launch.py's rig_nice, peer_nice).
RIG_NICE = PEER_NICE = -10


def start_peers(graph: Graph, overlay: Path | None, *, nice: int = PEER_NICE) -> list[Process]:
    """Each simulated peer in a process of its own at ``nice``, as the launch file starts them (a
    peer stands in for a separate machine; its serving threads ask for SCHED_FIFO themselves)."""
    niced = ('--nice', str(nice))
    return [graph.start(n, 'compose', n, *niced, params=node_params(n, overlay)) for n in PEER_NODES]


def free_port() -> int:
    """A TCP port on loopback that nothing listens on now."""
    import socket

    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port: int = s.getsockname()[1]
        return port


def sim_overlay(workdir: Path, checkpoint: Path | None, **sections: dict[str, object]) -> Path:
    """The test's parameters over config/sim.yaml: private ports and pty, bag folder, checkpoint.

    Private ports and a private forceps link let the graph run beside another one; the camera
    gets :data:`SIM_CAMERA_EXTRINSICS` (published on ``/tf_static``). ``sections`` add node
    sections, or parameters to one (merged with the above, two levels deep).
    """
    elfin, ft, haptic = free_port(), free_port(), free_port()
    link = str(workdir / 'forceps_pty')
    overlay: dict[str, dict[str, object]] = {
        'elfin_sim': {'port': elfin},
        'teleop': {'elfin': {'port': elfin}},
        'elfin_driver': {'elfin': {'port': elfin}},
        'ft_sim': {'port': ft},
        'ft_sensor': {'sensor': {'host': '127.0.0.1', 'port': ft}},
        'touch_x_bridge': {'server': {'port': haptic}},
        'touch_x_sim': {'sender': {'port': haptic}},
        'forceps_sim': {'link': link},
        'forceps_bridge': {'forceps': {'port': link}},
        'camera': {'extrinsics': SIM_CAMERA_EXTRINSICS},
        'recorder': {'output_dir': str(workdir / 'bags'), 'bag_name': 'session'},
    }
    if checkpoint is not None:
        overlay['force_estimator'] = {'checkpoint': str(checkpoint), 'device': 'cpu'}
    for node, params in sections.items():
        section = overlay.setdefault(node, {})
        for key, value in params.items():  # one level deeper: {'sender': {'rate_hz': ...}} keeps the port
            given = section.get(key)
            merge = isinstance(given, dict) and isinstance(value, dict)
            section[key] = {**given, **value} if merge else value  # type: ignore[dict-item]
    return write_overlay(workdir / 'overlay.yaml', overlay)


def cpu_seconds(process: Process) -> float:
    """User + system CPU time of ``process`` so far (s), from ``/proc``."""
    fields = Path(f'/proc/{process.popen.pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class LiveProbe:
    """What ``tests/rosgraph_probe.py`` writing to ``path`` has seen so far (its ``.live.json``)."""

    def __init__(self, path: Path) -> None:
        self.path = path.with_suffix('.live.json')

    def snapshot(self) -> dict[str, Any]:
        """Arrival counts per topic and the last diagnostic values per status name (empty at first)."""
        try:
            data: dict[str, Any] = json.loads(self.path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return {'arrivals': {}, 'diagnostic_values': {}}
        return data

    def arrivals(self, topic: str) -> int:
        """Messages of ``topic`` received so far."""
        return int(self.snapshot()['arrivals'].get(topic, 0))

    def status(self, name: str) -> dict[str, str]:
        """The last values of the diagnostic status ``name`` (empty if none arrived)."""
        values: dict[str, str] = self.snapshot()['diagnostic_values'].get(name, {})
        return values


def cpu_hogs(count: int) -> list[subprocess.Popen[bytes]]:
    """``count`` processes that each keep one core busy at normal priority (stop with :func:`stop_hogs`)."""
    return [
        subprocess.Popen([sys.executable, '-c', 'while True: pass'], start_new_session=True)
        for _ in range(count)
    ]


def stop_hogs(hogs: Sequence[subprocess.Popen[bytes]]) -> None:
    """Kill the processes of :func:`cpu_hogs`."""
    for hog in hogs:
        hog.kill()
        hog.wait()


def realtime_allowed() -> str | None:
    """None when this user may ask for ``SCHED_FIFO``, else why not (a child process tries)."""
    probe = 'import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))'
    run = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True)
    return None if run.returncode == 0 else run.stderr.strip().splitlines()[-1]
