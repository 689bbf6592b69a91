"""rosbag2 (Jazzy) MCAP bags: :class:`BagWriter` and :class:`BagReader`.

A bag is a directory ``<name>/`` holding ``metadata.yaml`` and ``<name>_0.mcap``, laid out as
``ros2 bag record -s mcap`` does on Jazzy (metadata version 9):

- MCAP header profile ``ros2``; one schema per type (name ``pkg/msg/Type``, encoding
  ``ros2msg``, data = the rosbag2 concatenated ``.msg`` definition); one channel per topic
  (message encoding ``cdr``, metadata ``offered_qos_profiles`` (YAML text) and
  ``topic_type_hash`` (RIHS01)); a ``rosbag2`` metadata record with ``serialized_metadata``;
  CDR payloads; ``log_time`` = receive time and ``publish_time`` = send time [ns].
- Chunked, uncompressed (the rosbag2 default), with chunk, data-section and summary CRCs,
  message indexes and a summary section with statistics.

Payloads are bytes; only :meth:`BagWriter.write_message` and :meth:`BagReader.decoded` use
``rclpy.serialization`` (imported lazily), so the writer and the raw reader are ROS-free.
"""
from __future__ import annotations

import os
import struct
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

import yaml

from slq_mpc.bags.interfaces import (message_class, message_definition, normalize_type_name,
                                     type_hash)
from slq_mpc.bags.errors import BagError

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
LIBRARY = 'slq_mpc.bags'
DEFAULT_CHUNK_SIZE = 768 * 1024  # [bytes], as rosbag2_storage_mcap
INFINITE_SEC, INFINITE_NSEC = 9223372036, 854775807  # RMW_DURATION_INFINITE

# ---------------------------------------------------------------------------------------------
# QoS in rosbag2 v9 form: a dict with string enums and {sec, nsec} durations.

_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                4: 'best_available'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
               4: 'best_available'}
_LIVELINESS = {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
               5: 'best_available'}


def _ns_to_rmw_time(ns: int) -> dict:
    return {'sec': int(ns) // 1_000_000_000, 'nsec': int(ns) % 1_000_000_000}


def _rmw_time_to_ns(t: dict) -> int:
    return int(t.get('sec', 0)) * 1_000_000_000 + int(t.get('nsec', 0))


def qos_dict(history: str = 'keep_last', depth: int = 10, reliability: str = 'reliable',
             durability: str = 'volatile', liveliness: str = 'automatic') -> dict:
    """A rosbag2 v9 QoS profile dict with infinite deadline/lifespan/lease (ROS defaults)."""
    inf = {'sec': INFINITE_SEC, 'nsec': INFINITE_NSEC}
    return {'history': history, 'depth': int(depth), 'reliability': reliability,
            'durability': durability, 'deadline': dict(inf), 'lifespan': dict(inf),
            'liveliness': liveliness, 'liveliness_lease_duration': dict(inf),
            'avoid_ros_namespace_conventions': False}


def qos_to_dict(profile: Any) -> dict:
    """An ``rclpy.qos.QoSProfile`` as a rosbag2 v9 QoS dict (what ``ros2 bag record`` stores)."""
    return {
        'history': _HISTORY.get(int(profile.history), 'unknown'),
        'depth': int(profile.depth),
        'reliability': _RELIABILITY.get(int(profile.reliability), 'unknown'),
        'durability': _DURABILITY.get(int(profile.durability), 'unknown'),
        'deadline': _ns_to_rmw_time(profile.deadline.nanoseconds),
        'lifespan': _ns_to_rmw_time(profile.lifespan.nanoseconds),
        'liveliness': _LIVELINESS.get(int(profile.liveliness), 'unknown'),
        'liveliness_lease_duration': _ns_to_rmw_time(
            profile.liveliness_lease_duration.nanoseconds),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


def _enum_from(table: dict, value: Any, field: str) -> int:
    if isinstance(value, int) and not isinstance(value, bool):  # version <= 8 integers
        return value
    inverse = {v: k for k, v in table.items()}
    if value not in inverse:
        raise BagError(f'QoS {field} {value!r} is not one of {sorted(inverse)}')
    return inverse[value]


def qos_from_dict(d: dict) -> Any:
    """A rosbag2 QoS dict -> ``rclpy.qos.QoSProfile`` for a replay publisher.

    As ``ros2 bag play``: an unknown/system history becomes keep-last depth 10; unknown
    reliability/durability/liveliness fall back to the ROS defaults; infinite times are kept.
    """
    from rclpy.duration import Duration
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)
    hist = _enum_from(_HISTORY, d.get('history', 'unknown'), 'history')
    depth = int(d.get('depth', 0))
    if hist == HistoryPolicy.KEEP_ALL:
        prof = QoSProfile(history=HistoryPolicy.KEEP_ALL)
    else:
        prof = QoSProfile(history=HistoryPolicy.KEEP_LAST,
                          depth=depth if hist == HistoryPolicy.KEEP_LAST and depth > 0 else 10)
    rel = _enum_from(_RELIABILITY, d.get('reliability', 'reliable'), 'reliability')
    dur = _enum_from(_DURABILITY, d.get('durability', 'volatile'), 'durability')
    live = _enum_from(_LIVELINESS, d.get('liveliness', 'automatic'), 'liveliness')
    prof.reliability = rel if rel in (1, 2) else ReliabilityPolicy.RELIABLE
    prof.durability = dur if dur in (1, 2) else DurabilityPolicy.VOLATILE
    prof.liveliness = live if live in (1, 3) else LivelinessPolicy.AUTOMATIC
    for name in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        t = d.get(name)
        if isinstance(t, dict):
            ns = _rmw_time_to_ns(t)
            if (int(t.get('sec', 0)), int(t.get('nsec', 0))) != (INFINITE_SEC, INFINITE_NSEC) \
                    and ns > 0:
                setattr(prof, name, Duration(nanoseconds=ns))
    prof.avoid_ros_namespace_conventions = bool(d.get('avoid_ros_namespace_conventions', False))
    return prof


def dump_qos_profiles(profiles: Iterable[dict]) -> str:
    """The YAML text rosbag2 stores in the channel's ``offered_qos_profiles`` metadata."""
    profiles = list(profiles)
    if not profiles:
        return '[]'
    return yaml.safe_dump(profiles, default_flow_style=False, sort_keys=False).rstrip('\n')


def parse_qos_profiles(value: Any, where: str = '') -> tuple[dict, ...]:
    """``offered_qos_profiles`` as found in metadata.yaml (v9 list or <= v8 YAML string)
    or MCAP channel metadata (YAML string) -> tuple of QoS dicts."""
    if value is None or value == '':
        return ()
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise BagError(f'{where}: offered_qos_profiles is not YAML: {exc}') from None
        if value is None:
            return ()
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise BagError(f'{where}: offered_qos_profiles must be a list of QoS mappings')
    return tuple(value)


# ---------------------------------------------------------------------------------------------
# metadata.yaml in yaml-cpp's block layout (sequences indented under their key).

class _Dumper(yaml.SafeDumper):
    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


_Dumper.add_representer(type(None), lambda d, _: d.represent_scalar('tag:yaml.org,2002:null', '~'))


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag.

    name: topic name; type: ``pkg/msg/Type``; serialization_format: ``cdr``;
    qos_profiles: offered QoS (rosbag2 v9 dicts); type_hash: RIHS01 string;
    message_count: messages on the topic; channel_id: MCAP channel id (0 before writing).
    """

    name: str
    type: str
    serialization_format: str = 'cdr'
    qos_profiles: tuple = ()
    type_hash: str = ''
    message_count: int = 0
    channel_id: int = 0


@dataclass(frozen=True)
class BagMessage:
    """One serialized message: topic, type (``pkg/msg/Type``), CDR ``data``,
    ``log_time`` (receive) and ``publish_time`` (send) [ns], channel ``sequence``."""

    topic: str
    type: str
    data: bytes
    log_time: int
    publish_time: int
    sequence: int = 0

    @property
    def log_time_s(self) -> float:
        return self.log_time * 1e-9


def _metadata_dict(topics: list[TopicInfo], file_name: str, start_ns: int,
                   duration_ns: int, count: int, custom_data: dict | None) -> dict:
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': int(duration_ns)},
        'starting_time': {'nanoseconds_since_epoch': int(start_ns)},
        'message_count': int(count),
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.type,
                                'serialization_format': t.serialization_format,
                                'offered_qos_profiles': [dict(q) for q in t.qos_profiles],
                                'type_description_hash': t.type_hash},
             'message_count': int(t.message_count)} for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name,
                   'starting_time': {'nanoseconds_since_epoch': int(start_ns)},
                   'duration': {'nanoseconds': int(duration_ns)},
                   'message_count': int(count)}],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }


def dump_metadata(info: dict) -> str:
    """``metadata.yaml`` text for a ``rosbag2_bagfile_information`` dict."""
    return yaml.dump({'rosbag2_bagfile_information': info}, Dumper=_Dumper,
                     default_flow_style=False, sort_keys=False)


# ---------------------------------------------------------------------------------------------

class BagWriter:
    """Write a rosbag2 Jazzy MCAP bag directory.

    ``path`` must not exist or be an empty directory. Topics are added with :meth:`add_topic`
    (type, offered QoS, type hash: computed from the type description when not given), then
    messages with :meth:`write` (CDR bytes) or :meth:`write_message` (a message object).
    :meth:`close` (also on ``with`` exit, even after an error) writes the summary, the
    ``rosbag2`` metadata record and ``metadata.yaml``. Thread-safe.
    """

    def __init__(self, path: str | os.PathLike, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 custom_data: dict | None = None):
        from mcap.writer import CompressionType, Writer
        from mcap import __version__ as mcap_version

        self.path = Path(path)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagError(f'bag output {self.path} already exists and is not an empty directory')
        self.path.mkdir(parents=True, exist_ok=True)
        self.file_name = f'{self.path.name}_0.mcap'
        self._fh = open(self.path / self.file_name, 'wb')
        self._writer = Writer(self._fh, chunk_size=chunk_size, compression=CompressionType.NONE,
                              enable_crcs=True, enable_data_crcs=True)
        self._writer.start(profile='ros2', library=f'{LIBRARY}; mcap-python {mcap_version}')
        self._lock = threading.Lock()
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, TopicInfo] = {}
        self._counts: dict[str, int] = {}
        self._start: int | None = None
        self._end: int | None = None
        self._custom_data = custom_data
        self._closed = False

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def has_topic(self, name: str) -> bool:
        return name in self._topics

    def add_topic(self, name: str, type_name: str, qos_profiles: Iterable[dict] = (),
                  topic_type_hash: str | None = None) -> TopicInfo:
        """Register topic ``name`` of type ``type_name``; a repeat with the same type is a no-op.

        qos_profiles: the publishers' offered QoS (rosbag2 v9 dicts, see :func:`qos_to_dict`).
        """
        type_name = normalize_type_name(type_name)
        with self._lock:
            self._check_open()
            if name in self._topics:
                if self._topics[name].type != type_name:
                    raise BagError(f'{self.path}: topic {name} already has type '
                                   f'{self._topics[name].type}, not {type_name}')
                return self._topics[name]
            th = topic_type_hash if topic_type_hash else type_hash(type_name)
            if type_name not in self._schemas:
                self._schemas[type_name] = self._writer.register_schema(
                    name=type_name, encoding='ros2msg',
                    data=message_definition(type_name).encode('utf-8'))
            qos = tuple(dict(q) for q in qos_profiles)
            cid = self._writer.register_channel(
                topic=name, message_encoding='cdr', schema_id=self._schemas[type_name],
                metadata={'offered_qos_profiles': dump_qos_profiles(qos),
                          'topic_type_hash': th})
            info = TopicInfo(name, type_name, 'cdr', qos, th, 0, cid)
            self._topics[name] = info
            self._counts[name] = 0
            return info

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None
              ) -> None:
        """Append CDR ``data`` on ``topic`` received at ``log_time`` [ns] (sent at
        ``publish_time`` [ns], default ``log_time``)."""
        log_time = int(log_time)
        with self._lock:
            self._check_open()
            info = self._topics.get(topic)
            if info is None:
                raise BagError(f'{self.path}: topic {topic} was not added to the bag')
            if log_time < 0:
                raise BagError(f'{self.path}: negative log time {log_time} on {topic}')
            seq = self._counts[topic]
            self._writer.add_message(channel_id=info.channel_id, log_time=log_time,
                                     data=bytes(data),
                                     publish_time=log_time if publish_time is None
                                     else int(publish_time), sequence=seq)
            self._counts[topic] = seq + 1
            self._start = log_time if self._start is None else min(self._start, log_time)
            self._end = log_time if self._end is None else max(self._end, log_time)

    def write_message(self, topic: str, msg: Any, log_time: int,
                      publish_time: int | None = None) -> None:
        """Serialize ``msg`` with rclpy and :meth:`write` it; adds the topic if needed."""
        from rclpy.serialization import serialize_message
        if topic not in self._topics:
            t = type(msg)
            self.add_topic(topic, f'{t.__module__.split(".")[0]}/msg/{t.__name__}')
        self.write(topic, serialize_message(msg), log_time, publish_time)

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f'{self.path}: bag writer is closed')

    def topics(self) -> dict[str, TopicInfo]:
        """The topics so far, with their message counts."""
        with self._lock:
            return {n: _with_count(t, self._counts[n]) for n, t in self._topics.items()}

    def close(self) -> Path:
        """Finish the MCAP file and write ``metadata.yaml``; idempotent. Returns the bag dir."""
        with self._lock:
            if self._closed:
                return self.path
            self._closed = True
            try:
                topics = [_with_count(t, self._counts[n]) for n, t in self._topics.items()]
                count = sum(self._counts.values())
                start = self._start or 0
                duration = (self._end - self._start) if self._start is not None else 0
                info = _metadata_dict(topics, self.file_name, start, duration, count,
                                      self._custom_data)
                self._writer.add_metadata('rosbag2', {
                    'serialized_metadata': yaml.dump(info, Dumper=_Dumper,
                                                     default_flow_style=False,
                                                     sort_keys=False)})
                self._writer.finish()
            finally:
                self._fh.close()
            tmp = self.path / (METADATA_FILE + '.tmp')
            tmp.write_text(dump_metadata(info), encoding='utf-8')
            os.replace(tmp, self.path / METADATA_FILE)
            return self.path


def _with_count(t: TopicInfo, n: int) -> TopicInfo:
    return TopicInfo(t.name, t.type, t.serialization_format, t.qos_profiles, t.type_hash, n,
                     t.channel_id)


# ---------------------------------------------------------------------------------------------

_READ_ERRORS = (ValueError, KeyError, IndexError, EOFError, OSError, struct.error,
                UnicodeDecodeError, AssertionError)


def _mcap_errors() -> tuple:
    from mcap.exceptions import McapError
    return (McapError,) + _READ_ERRORS


def resolve_bag(path: str | os.PathLike) -> tuple[Path, dict]:
    """Bag directory (or its ``metadata.yaml``) -> (directory, ``rosbag2_bagfile_information``)."""
    p = Path(path)
    if p.is_file() and p.name == METADATA_FILE:
        p = p.parent
    meta_path = p / METADATA_FILE
    if not p.is_dir():
        raise BagError(f'bag {p} does not exist or is not a directory')
    try:
        doc = yaml.safe_load(meta_path.read_text(encoding='utf-8'))
    except OSError as exc:
        raise BagError(f'bag {p}: cannot read {meta_path} ({exc})') from None
    except yaml.YAMLError as exc:
        raise BagError(f'bag {p}: {meta_path} is not valid YAML ({exc})') from None
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'bag {p}: {meta_path} has no rosbag2_bagfile_information mapping')
    for key in ('version', 'storage_identifier', 'relative_file_paths',
                'topics_with_message_count', 'message_count'):
        if key not in info:
            raise BagError(f'bag {p}: {meta_path} lacks field {key!r}')
    if info['storage_identifier'] != 'mcap':
        raise BagError(f'bag {p}: storage {info["storage_identifier"]!r} is not mcap')
    return p, info


class BagReader:
    """Read a rosbag2 MCAP bag directory written by rosbag2 or :class:`BagWriter`.

    Opening checks metadata.yaml, the MCAP magic, header and summary (a truncated file has
    none) and that every channel has a ``ros2msg`` schema; chunk CRCs are checked as chunks are
    read. Every failure is a :class:`BagError` naming the file (and topic/type).
    """

    def __init__(self, path: str | os.PathLike):
        from mcap.reader import make_reader

        self.path, self.metadata = resolve_bag(path)
        files = self.metadata['relative_file_paths'] or []
        if len(files) != 1:
            raise BagError(f'bag {self.path}: expected one storage file, found {files}')
        self.file = self.path / files[0]
        errors = _mcap_errors()
        try:
            self._fh = open(self.file, 'rb')
        except OSError as exc:
            raise BagError(f'bag {self.path}: cannot open {self.file} ({exc})') from None
        try:
            self._reader = make_reader(self._fh, validate_crcs=True)
            self.header = self._reader.get_header()
            summary = self._reader.get_summary()
        except errors as exc:
            self._fh.close()
            raise BagError(f'{self.file}: not a readable MCAP file, truncated or corrupt '
                           f'({type(exc).__name__}: {exc})') from None
        if summary is None:
            self._fh.close()
            raise BagError(f'{self.file}: MCAP file has no summary section (truncated or not '
                           'closed)')
        self.summary = summary
        self.topics: dict[str, TopicInfo] = {}
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            if schema is None:
                raise BagError(f'{self.file}: channel {ch.topic} has no schema')
            self.topics[ch.topic] = TopicInfo(
                ch.topic, schema.name, ch.message_encoding,
                parse_qos_profiles(ch.metadata.get('offered_qos_profiles', ''),
                                   f'{self.file} channel {ch.topic}'),
                ch.metadata.get('topic_type_hash', ''), int(counts.get(cid, 0)), cid)

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._fh.close()

    @property
    def message_count(self) -> int:
        return int(self.summary.statistics.message_count) if self.summary.statistics else 0

    @property
    def start_time(self) -> int:
        """First log time [ns]."""
        return int(self.summary.statistics.message_start_time) if self.summary.statistics else 0

    @property
    def end_time(self) -> int:
        """Last log time [ns]."""
        return int(self.summary.statistics.message_end_time) if self.summary.statistics else 0

    def _check_topics(self, topics: Iterable[str] | None) -> list[str] | None:
        if topics is None:
            return None
        topics = list(topics)
        missing = [t for t in topics if t not in self.topics]
        if missing:
            raise BagError(f'bag {self.path}: topic(s) {missing} not in bag; it has '
                           f'{sorted(self.topics)}')
        return topics

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Serialized messages in log-time order (optionally only ``topics``; each must exist)."""
        sel = self._check_topics(topics)
        errors = _mcap_errors()
        it = self._reader.iter_messages(topics=sel, log_time_order=True)
        while True:
            try:
                schema, channel, m = next(it)
            except StopIteration:
                return
            except errors as exc:
                raise BagError(f'{self.file}: corrupt data while reading messages '
                               f'({type(exc).__name__}: {exc})') from None
            yield BagMessage(channel.topic, schema.name if schema else '', bytes(m.data),
                             int(m.log_time), int(m.publish_time), int(m.sequence))

    def read_all(self, topics: Iterable[str] | None = None) -> list[BagMessage]:
        """All selected messages, or a :class:`BagError` (never a partial list)."""
        return list(self.messages(topics))

    def decoded(self, topics: Iterable[str] | None = None) -> Iterator[tuple[BagMessage, Any]]:
        """(BagMessage, message object) pairs, deserialized with rclpy into the schema's type."""
        from rclpy.serialization import deserialize_message
        for bm in self.messages(topics):
            try:
                cls = message_class(bm.type)
            except BagError as exc:
                raise BagError(f'{self.file}: topic {bm.topic}: {exc}') from None
            try:
                msg = deserialize_message(bm.data, cls)
            except Exception as exc:  # noqa: BLE001 - rclpy raises assorted types
                raise BagError(f'{self.file}: topic {bm.topic}: message at log time '
                               f'{bm.log_time} ns does not decode as {bm.type} ({exc})') from None
            yield bm, msg

    def metadata_records(self) -> dict[str, dict]:
        """MCAP metadata records by name (e.g. ``rosbag2``)."""
        try:
            return {m.name: dict(m.metadata) for m in self._reader.iter_metadata()}
        except _mcap_errors() as exc:
            raise BagError(f'{self.file}: corrupt metadata record ({exc})') from None


def read_bag(path: str | os.PathLike, topics: Iterable[str] | None = None
             ) -> list[tuple[BagMessage, Any]]:
    """All (BagMessage, decoded message) pairs of a bag, in log-time order, or a BagError."""
    with BagReader(path) as r:
        return list(r.decoded(topics))
