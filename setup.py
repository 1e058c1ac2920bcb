"""ament_python package ``dafoes_ros`` (also a plain pip-installable package)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'dafoes_ros'

#: ``ros2 run dafoes_ros <name>`` executables: name -> module holding ``main``.
NODE_EXECUTABLES = {
    'compose': 'dafoes_ros.nodes.compose',
    'elfin_driver': 'dafoes_ros.nodes.elfin_driver',
    'elfin_sim': 'dafoes_ros.nodes.elfin_sim',
    'camera': 'dafoes_ros.nodes.camera',
    'forceps_bridge': 'dafoes_ros.nodes.forceps_bridge',
    'force_estimator': 'dafoes_ros.nodes.force_estimator',
    'ft_sensor': 'dafoes_ros.nodes.ft_sensor',
    'ft_compensation': 'dafoes_ros.nodes.ft_compensation',
    'ft_sim': 'dafoes_ros.nodes.ft_sim',
    'forceps_sim': 'dafoes_ros.nodes.forceps_sim',
    'lifecycle': 'dafoes_ros.nodes.lifecycle_command',
    'recorder': 'dafoes_ros.nodes.recorder',
    'synthetic_source': 'dafoes_ros.nodes.synthetic_source',
    'teleop': 'dafoes_ros.nodes.teleop',
    'touch_x_bridge': 'dafoes_ros.nodes.touch_x_bridge',
    'touch_x_sim': 'dafoes_ros.nodes.touch_x_sim',
}

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE, f'{PACKAGE}.*']),
    package_data={f'{PACKAGE}.sim': ['data/*.csv']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/launch', glob('launch/*.launch.py')),
        (f'share/{PACKAGE}/config', glob('config/*.yaml') + glob('config/*.xml')),
        (f'share/{PACKAGE}/msg', glob('dafoes_msgs/msg/*.msg')),
    ],
    python_requires='>=3.11,<3.13',
    install_requires=[
        'numpy>=1.26',
        'scipy>=1.11',
        'PyYAML>=6.0',
        'rosbags==0.11.9',
        'isal>=1.6',  # zlib's CRC-32 at ISA-L speed: the converter checks every MCAP chunk
        'mcap==1.6.0',  # the MCAP writer (chunk CRCs, lz4/zstd) and the index of damaged bags
        'opencv-python-headless>=4.9',
        'fpng==0.1.0',
        'tqdm>=4.66',
        'threadpoolctl>=3.1',  # the servo loop's BLAS without worker threads (realtime/process.py)
        'pin>=2.7',  # 4.1.0 in constraints.txt; 2.7 where numpy 1.26 must stay (constraints-jazzy.txt)
    ],
    extras_require={
        'learning': [
            'torch==2.14.1',
            'torchvision==0.29.1',
            'tensorboard>=2.16',
            'matplotlib>=3.8',
            # the frame encoder exported to ONNX, run on the CPU (learning/inference/export.py)
            'onnx>=1.17',
            'onnxruntime>=1.20',
            'openvino>=2024.4',
            'nncf>=2.14',  # OpenVINO's post-training int8 quantization (the transformer scheme for a ViT)
        ],
        'devices': ['pyserial>=3.5', 'bleak>=0.22'],
        'fem': ['felupe>=11.3'],  # the finite-element reference of the phantom (sim/fem_reference.py)
        'dev': [
            'felupe>=11.3',
            'pytest>=8',
            'pytest-xdist>=3.5',
            'pytest-timeout>=2.3',
            'hypothesis>=6.100',
            'mcap-ros2-support==0.6.0',
            'colcon-core==0.21.3',
            'colcon-ros==0.5.0',
            'colcon-package-information==0.4.1',
            'colcon-defaults==0.2.9',
            'mypy>=1.10',
            'ruff>=0.5',
        ],
    },
    zip_safe=True,
    maintainer='dafoes_ros maintainers',
    maintainer_email='dafoes@example.org',
    description='ROS 2 node suite for sensorless force estimation on the DaFoEs rig.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'dafoes = dafoes_ros.cli.main:main',
            *(f'{name} = {module}:main' for name, module in NODE_EXECUTABLES.items()),
        ],
    },
)
