"""Bag writer / reader / validator: round trips, rosbag2 layout, bad input (no DDS)."""
from __future__ import annotations

import json
import struct

import pytest
import yaml

pytest.importorskip('rclpy')
pytest.importorskip('mcap')

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from geometry_msgs.msg import PointStamped, PoseStamped  # noqa: E402
from nav_msgs.msg import Odometry, Path  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402

from slq_mpc.bags import interfaces  # noqa: E402
from slq_mpc.bags.bagfile import (BagReader, BagWriter, dump_metadata, qos_dict,  # noqa: E402
                                  read_bag)
from slq_mpc.bags.validate import validate_bag  # noqa: E402
from slq_mpc.bags.errors import BagError  # noqa: E402

TYPES = {
    '/odom': 'nav_msgs/msg/Odometry',
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/goal_pose': 'geometry_msgs/msg/PoseStamped',
    '/goal_path': 'nav_msgs/msg/Path',
    '/ee_target': 'geometry_msgs/msg/PointStamped',
    '/slq_mpc/plan': 'std_msgs/msg/Float64MultiArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/clock': 'rosgraph_msgs/msg/Clock',
}


def _stamp(msg, i):
    msg.header.stamp.sec = 100 + i
    msg.header.stamp.nanosec = 1000 * i
    msg.header.frame_id = 'odom'
    return msg


def make_message(topic: str, i: int):
    """A message of the topic's type with values that depend on ``i``."""
    if topic == '/odom':
        m = _stamp(Odometry(), i)
        m.child_frame_id = 'base_link'
        m.pose.pose.position.x = 0.5 * i
        m.pose.pose.orientation.z = 0.1 * i
        m.pose.covariance[7] = 0.01 * (i + 1)
        m.twist.twist.angular.z = -0.2 * i
        return m
    if topic == '/joint_states':
        m = _stamp(JointState(), i)
        m.name = [f'joint_{k}' for k in range(6)]
        m.position = [0.1 * k + i for k in range(6)]
        m.velocity = [-0.01 * k for k in range(6)]
        return m
    if topic == '/goal_pose':
        m = _stamp(PoseStamped(), i)
        m.pose.position.x, m.pose.position.y = 3.0 + i, -1.5
        m.pose.orientation.w = 1.0
        return m
    if topic == '/goal_path':
        m = _stamp(Path(), i)
        for k in range(3):
            p = _stamp(PoseStamped(), k)
            p.pose.position.x = float(k + i)
            m.poses.append(p)
        return m
    if topic == '/ee_target':
        m = _stamp(PointStamped(), i)
        m.point.x, m.point.y, m.point.z = 1.0, 2.0 + i, 1.2
        return m
    if topic == '/slq_mpc/plan':
        m = Float64MultiArray()
        m.layout.dim = [MultiArrayDimension(label='nodes', size=3, stride=6),
                        MultiArrayDimension(label='values', size=2, stride=2)]
        m.layout.data_offset = 1
        m.data = [float(i), 1.5, -2.25, 3.0, 4.5e-3, 1e6, 7.0]
        return m
    if topic == '/diagnostics':
        m = _stamp(DiagnosticArray(), i)
        m.status = [DiagnosticStatus(level=DiagnosticStatus.WARN, name='slq', message=f'it {i}',
                                     hardware_id='if1',
                                     values=[KeyValue(key='iters', value=str(i))])]
        return m
    m = Clock()
    m.clock.sec, m.clock.nanosec = 5 + i, 250 * i
    return m


def write_all_types(path, n=4):
    """A bag with ``n`` messages on each project topic, interleaved, 10 ms apart."""
    sent = []
    with BagWriter(path) as w:
        for topic, tname in TYPES.items():
            w.add_topic(topic, tname, [qos_dict(depth=5)])
        t = 1_700_000_000_000_000_000
        for i in range(n):
            for topic in TYPES:
                msg = make_message(topic, i)
                w.write_message(topic, msg, t, t - 1000)
                sent.append((topic, t, msg))
                t += 10_000_000
    return sent


def test_bags_round_trip_every_project_type(tmp_path):
    bag = tmp_path / 'rt'
    sent = write_all_types(bag)
    report = validate_bag(bag)
    assert report.ok, str(report)
    assert report.decoded == len(sent) == report.message_count
    got = read_bag(bag)
    assert len(got) == len(sent)
    for (topic, t, msg), (bm, back) in zip(sent, got):
        assert bm.topic == topic and bm.log_time == t and bm.publish_time == t - 1000
        assert bm.type == TYPES[topic]
        assert type(back) is type(msg) and back == msg


def test_bags_schema_text_decodes_with_independent_cdr_reader(tmp_path):
    """mcap_ros2 parses the stored .msg text and decodes the CDR itself (no rclpy)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    bag = tmp_path / 'indep'
    sent = write_all_types(bag, n=2)
    with open(bag / 'indep_0.mcap', 'rb') as fh:
        decoded = [(c.topic, m) for _s, c, _r, m in
                   make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert len(decoded) == len(sent)
    for (topic, _t, msg), (dtopic, d) in zip(sent, decoded):
        assert dtopic == topic
        if topic == '/odom':
            assert d.pose.pose.position.x == msg.pose.pose.position.x
            assert d.pose.covariance[7] == msg.pose.covariance[7]
            assert d.child_frame_id == 'base_link'
        elif topic == '/joint_states':
            assert list(d.name) == list(msg.name)
            assert list(d.position) == list(msg.position)
        elif topic == '/goal_path':
            assert [p.pose.position.x for p in d.poses] == [p.pose.position.x for p in msg.poses]
        elif topic == '/slq_mpc/plan':
            assert list(d.data) == list(msg.data)
            assert [x.label for x in d.layout.dim] == ['nodes', 'values']
        elif topic == '/diagnostics':
            assert d.status[0].values[0].value == msg.status[0].values[0].value
        elif topic == '/clock':
            assert (d.clock.sec, d.clock.nanosec) == (msg.clock.sec, msg.clock.nanosec)


def test_bags_layout_matches_rosbag2_jazzy(tmp_path):
    from mcap.reader import make_reader
    bag = tmp_path / 'layout'
    write_all_types(bag, n=3)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['relative_file_paths'] == ['layout_0.mcap']
    assert meta['ros_distro'] == 'jazzy' and 'custom_data' in meta
    assert meta['compression_format'] == '' and meta['compression_mode'] == ''
    assert meta['message_count'] == 3 * len(TYPES)
    assert meta['duration']['nanoseconds'] == (3 * len(TYPES) - 1) * 10_000_000
    odom = next(e for e in meta['topics_with_message_count']
                if e['topic_metadata']['name'] == '/odom')
    assert odom['message_count'] == 3
    assert odom['topic_metadata']['offered_qos_profiles'][0]['depth'] == 5
    assert odom['topic_metadata']['offered_qos_profiles'][0]['reliability'] == 'reliable'
    with open(bag / 'layout_0.mcap', 'rb') as fh:
        r = make_reader(fh)
        assert r.get_header().profile == 'ros2'
        s = r.get_summary()
        assert s.statistics.chunk_count >= 1 and all(
            ci.compression == '' for ci in s.chunk_indexes)
        ch = {c.topic: c for c in s.channels.values()}
        sc = s.schemas[ch['/odom'].schema_id]
        assert sc.name == 'nav_msgs/msg/Odometry' and sc.encoding == 'ros2msg'
        text = sc.data.decode()
        root = (interfaces.share_dir('nav_msgs') / 'msg' / 'Odometry.msg').read_text()
        assert text.startswith(root)
        sep = '\n' + '=' * 80 + '\n'
        parts = text.split(sep)
        names = [p.split('\n', 1)[0] for p in parts[1:]]
        assert all(n.startswith('MSG: ') for n in names)
        assert len(names) == len(set(names))  # each dependency once
        assert {'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time',
                'MSG: geometry_msgs/Quaternion'} <= set(names)
        qos = yaml.safe_load(ch['/odom'].metadata['offered_qos_profiles'])
        assert qos == odom['topic_metadata']['offered_qos_profiles']
        assert ch['/odom'].metadata['topic_type_hash'] == \
            odom['topic_metadata']['type_description_hash']
        rec = {m.name: m.metadata for m in r.iter_metadata()}
        inner = yaml.safe_load(rec['rosbag2']['serialized_metadata'])
        assert inner['message_count'] == meta['message_count']


@pytest.mark.parametrize('tname', sorted(set(TYPES.values())))
def test_bags_type_hash_matches_shipped_hash(tname):
    """Our REP-2011 computation vs the hash rosidl generated at build time (same JSON file,
    but the build's value was computed by rosidl_generator_type_description)."""
    shipped = interfaces.type_description(tname)['type_hashes']
    assert shipped[0]['type_name'] == tname
    assert interfaces.type_hash(tname) == shipped[0]['hash_string']


def test_bags_type_hash_is_sensitive_to_the_description():
    d = json.loads(json.dumps(interfaces.type_description('geometry_msgs/msg/PointStamped')
                              ['type_description_msg']))
    h0 = interfaces.compute_type_hash(d)
    d['type_description']['fields'][1]['name'] = 'pointx'
    assert interfaces.compute_type_hash(d) != h0


def _good_bag(tmp_path, name='good'):
    bag = tmp_path / name
    write_all_types(bag, n=30)
    return bag, bag / f'{name}_0.mcap'


@pytest.mark.parametrize('keep', [0.5, 0.9, 0.999])
def test_bags_truncated_file_is_rejected(tmp_path, keep):
    bag, f = _good_bag(tmp_path)
    raw = f.read_bytes()
    f.write_bytes(raw[:int(len(raw) * keep)])
    with pytest.raises(BagError, match='good_0.mcap'):
        BagReader(bag)
    assert not validate_bag(bag).ok


def test_bags_corrupt_chunk_is_rejected(tmp_path):
    bag, f = _good_bag(tmp_path)
    raw = bytearray(f.read_bytes())
    i = raw.index(b'joint_3')  # inside a chunk's message payload
    raw[i] ^= 0x55
    f.write_bytes(bytes(raw))
    with BagReader(bag) as r, pytest.raises(BagError, match='good_0.mcap'):
        r.read_all()
    rep = validate_bag(bag)
    assert not rep.ok and any('crc' in e.lower() for e in rep.errors), str(rep)


def test_bags_corrupt_summary_is_rejected(tmp_path):
    bag, f = _good_bag(tmp_path)
    raw = bytearray(f.read_bytes())
    summary_start = struct.unpack_from('<Q', raw, len(raw) - 8 - 20)[0]
    i = raw.index(b'RIHS01_', summary_start) + 10
    raw[i] = ord('0') if raw[i] != ord('0') else ord('1')
    f.write_bytes(bytes(raw))
    rep = validate_bag(bag)
    assert not rep.ok and any('summary section CRC' in e for e in rep.errors), str(rep)


def test_bags_garbage_payload_is_reported_with_topic(tmp_path):
    bag = tmp_path / 'garbage'
    with BagWriter(bag) as w:
        w.add_topic('/odom', 'nav_msgs/msg/Odometry')
        w.write('/odom', b'\x00\x01\x00\x00\xff\xff\xff\x7f', 10)
    rep = validate_bag(bag)
    assert not rep.ok and any(e.startswith('/odom') for e in rep.errors), str(rep)
    with BagReader(bag) as r, pytest.raises(BagError, match='/odom'):
        list(r.decoded())


def test_bags_missing_topic_and_metadata(tmp_path):
    bag, _ = _good_bag(tmp_path)
    with BagReader(bag) as r, pytest.raises(BagError, match='/nope'):
        r.read_all(['/odom', '/nope'])
    (bag / 'metadata.yaml').unlink()
    with pytest.raises(BagError, match='metadata.yaml'):
        BagReader(bag)
    with pytest.raises(BagError, match='does not exist'):
        BagReader(tmp_path / 'absent')


def test_bags_unknown_type(tmp_path):
    with BagWriter(tmp_path / 'w') as w, pytest.raises(BagError, match='fake_msgs'):
        w.add_topic('/x', 'fake_msgs/msg/Nope')
    # a bag written elsewhere with a type this machine does not have
    from mcap.writer import Writer
    bag = tmp_path / 'unknown'
    bag.mkdir()
    with open(bag / 'unknown_0.mcap', 'wb') as fh:
        mw = Writer(fh)
        mw.start('ros2', 'test')
        sid = mw.register_schema('fake_msgs/msg/Nope', 'ros2msg', b'float64 x\n')
        cid = mw.register_channel('/x', 'cdr', sid, {'offered_qos_profiles': '[]',
                                                     'topic_type_hash': 'RIHS01_' + '0' * 64})
        mw.add_message(cid, 5, b'\x00\x01\x00\x00' + bytes(8), 5)
        mw.finish()
    info = {'version': 9, 'storage_identifier': 'mcap', 'relative_file_paths': ['unknown_0.mcap'],
            'message_count': 1, 'duration': {'nanoseconds': 0},
            'starting_time': {'nanoseconds_since_epoch': 5},
            'topics_with_message_count': [{'topic_metadata': {
                'name': '/x', 'type': 'fake_msgs/msg/Nope', 'serialization_format': 'cdr',
                'offered_qos_profiles': [], 'type_description_hash': 'RIHS01_' + '0' * 64},
                'message_count': 1}]}
    (bag / 'metadata.yaml').write_text(dump_metadata(info))
    with BagReader(bag) as r, pytest.raises(BagError, match=r'/x.*fake_msgs/msg/Nope'):
        list(r.decoded())
    rep = validate_bag(bag)
    assert not rep.ok and any('fake_msgs/msg/Nope' in e for e in rep.errors)


def test_bags_validator_catches_inconsistent_metadata(tmp_path):
    bag, _ = _good_bag(tmp_path)
    p = bag / 'metadata.yaml'
    doc = yaml.safe_load(p.read_text())
    doc['rosbag2_bagfile_information']['topics_with_message_count'][0]['message_count'] += 1
    doc['rosbag2_bagfile_information']['message_count'] += 1
    p.write_text(yaml.safe_dump(doc))
    rep = validate_bag(bag)
    assert not rep.ok
    assert any('/odom' in e and 'count' in e for e in rep.errors), str(rep)


def test_bags_writer_refuses_existing_bag_and_closed_writes(tmp_path):
    bag, _ = _good_bag(tmp_path)
    with pytest.raises(BagError, match='already exists'):
        BagWriter(bag)
    w = BagWriter(tmp_path / 'c')
    w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    w.close()
    with pytest.raises(BagError, match='closed'):
        w.write('/clock', b'', 1)
    assert validate_bag(tmp_path / 'c').ok
