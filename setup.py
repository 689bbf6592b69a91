"""ament_python / pip packaging for slq_mpc."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'slq_mpc'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE, PACKAGE + '.*']),
    package_data={PACKAGE: ['core/*.c', 'models/urdf/*.urdf']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/config/robots',
         glob('config/robots/*.yaml') + glob('config/robots/*.urdf')),
        ('share/' + PACKAGE + '/config/robots/licenses', glob('config/robots/licenses/*')),
    ],
    python_requires='>=3.10',
    install_requires=[
        'numpy', 'scipy', 'casadi>=3.6', 'pyyaml', 'matplotlib',
        'pybullet', 'mcap', 'urdfdom-py',
    ],
    extras_require={
        # On a real ROS 2 Jazzy install, rclpy and the messages come from /opt/ros.
        'ros': ['ros-jazzy-rclpy[fastrtps]', 'ros-jazzy-common-interfaces',
                'ros-jazzy-ament-index-python'],
        # robot descriptions not shipped here (TIAGo: config/robots/tiago.yaml)
        'robots': ['example-robot-data'],
        # pin (Pinocchio): the independent forward-kinematics oracle of the model tests
        # the Foxglove live view (``slq-mpc live-view``, ``slq-mpc demo --foxglove``)
        'viz': ['foxglove-sdk>=0.30'],
        # websockets + protobuf: the live view's tests read the Foxglove WebSocket protocol
        # mcap-ros2-support: an independent decoder of the recorded bags
        # crocoddyl: the third peer of the peer-solver tests (the peers extra for users)
        'test': ['pytest', 'pytest-timeout', 'flake8', 'colcon-common-extensions', 'catkin_pkg',
                 'mcap-ros2-support',
                 'pin', 'example-robot-data', 'foxglove-sdk>=0.30', 'websockets>=13',
                 'protobuf', 'crocoddyl'],
        # optional third peer of ``slq-mpc bench peers`` (skipped cleanly when missing)
        'peers': ['crocoddyl'],
        # py-spy: ``slq-mpc bench realtime --profile-s S`` (where the nodes spend their CPU)
        'profile': ['py-spy'],
    },
    zip_safe=True,
    maintainer='slq_mpc developers',
    maintainer_email='slq-mpc@example.com',
    description='Receding-horizon kinematic planning and control with Constrained SLQ.',
    license='BSD-3-Clause',
    entry_points={
        'console_scripts': [
            'slq-mpc = slq_mpc.cli:main',
            'planner = slq_mpc.ros.planner_node:main',
            'controller = slq_mpc.ros.controller_node:main',
            'simulator = slq_mpc.ros.simulator_node:main',
        ],
    },
)
