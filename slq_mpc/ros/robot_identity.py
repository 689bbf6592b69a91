"""The robot each node of a system runs, stated on ``robot_identity`` and checked.

The planner, controller and simulator each publish one ``std_msgs/String`` (JSON: node,
robot name, fingerprint, robot file) on ``robot_identity`` (relative: namespaced with the
node; reliable, transient local, so a node that starts later still sees it) and read the
others'. A peer whose robot fingerprint differs is a *conflict*: the controller then
commands zero, the planner publishes no plan and the simulator ignores commands, each
with an error naming both robots, until that peer states a matching robot.
"""
from __future__ import annotations

import json

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

IDENTITY_TOPIC = 'robot_identity'
IDENTITY_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


def identity(node_name: str, robot) -> dict:
    """The stated identity of ``robot`` (a MobileManipulator) on node ``node_name``."""
    return {'node': node_name, 'robot': robot.name, 'fingerprint': robot.fingerprint,
            'source': str(robot.source)}


def conflict_text(mine: dict, peer: dict) -> str:
    """'' when the two identities name the same robot, else the error naming both."""
    if peer.get('fingerprint') == mine['fingerprint']:
        return ''
    return (f"robot mismatch: {mine['node']} runs {mine['robot']!r} ({mine['source']}, "
            f"fingerprint {mine['fingerprint']}) but {peer.get('node', '?')} runs "
            f"{peer.get('robot', '?')!r} ({peer.get('source', '?')}, fingerprint "
            f"{peer.get('fingerprint', '?')}): set the same robot parameter on both")


class RobotIdentity:
    """Publishes this node's identity on ``topic`` and tracks conflicting peers."""

    def __init__(self, node, robot, topic: str = IDENTITY_TOPIC):
        self._node = node
        self.mine = identity(node.get_fully_qualified_name(), robot)
        self._conflicts: dict[str, str] = {}
        self.conflict = ''      #: the first conflict's text ('' when none)
        node.create_subscription(String, topic, self._on_identity, IDENTITY_QOS)
        self._pub = node.create_publisher(String, topic, IDENTITY_QOS)
        self._pub.publish(String(data=json.dumps(self.mine, sort_keys=True)))

    def _on_identity(self, msg: String) -> None:
        try:
            peer = json.loads(msg.data)
            if not isinstance(peer, dict):
                raise ValueError('not an object')
        except ValueError as exc:
            self._node.get_logger().warning(f'{IDENTITY_TOPIC}: unreadable message: {exc}')
            return
        name = str(peer.get('node', '?'))
        if name == self.mine['node']:
            return
        text = conflict_text(self.mine, peer)
        if text and self._conflicts.get(name) != text:
            self._node.get_logger().error(text)
        if text:
            self._conflicts[name] = text
        elif self._conflicts.pop(name, None):
            self._node.get_logger().info(f'{name} now runs the same robot')
        self.conflict = next(iter(self._conflicts.values()), '')
