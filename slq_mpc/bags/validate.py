"""Check a rosbag2 MCAP bag end to end: ``validate_bag(path) -> ValidationReport``.

Checks (each failure is one line in ``errors``):

- file: MCAP magic at both ends, footer, summary CRC; chunk and data-section CRCs (the mcap
  stream reader with ``validate_crcs=True`` over the whole file);
- ros2 profile: header profile ``ros2``; schemas ``pkg/msg/Type`` with encoding ``ros2msg``;
  channels with message encoding ``cdr`` and metadata ``offered_qos_profiles`` (YAML) and
  ``topic_type_hash`` (``RIHS01_`` + 64 hex, equal to the locally computed hash when the type
  is installed);
- messages: every payload deserialized with rclpy into the schema's type (and re-serialized
  to the same bytes, else a warning); log times non-decreasing per channel;
- counts: metadata.yaml total and per-topic counts = messages in the MCAP = summary statistics;
- metadata.yaml vs MCAP: same topics, types, type hashes and QoS; starting_time and duration
  from the log times; relative_file_paths / files; ``rosbag2`` metadata record present and
  consistent.
"""
from __future__ import annotations

import os
import re
import struct
import zlib
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.records import Channel, Message, Schema

from slq_mpc.bags.bagfile import METADATA_VERSION, parse_qos_profiles, resolve_bag
from slq_mpc.bags.interfaces import message_class, type_hash
from slq_mpc.bags.errors import BagError
from slq_mpc.bags.mcap_scan import McapRecords, scan_records

_MAGIC = b'\x89MCAP0\r\n'
_HASH_RE = re.compile(r'^RIHS01_[0-9a-f]{64}$')
_TYPE_RE = re.compile(r'^[a-zA-Z][a-zA-Z0-9_]*/msg/[a-zA-Z][a-zA-Z0-9_]*$')


@dataclass(frozen=True)
class ValidationReport:
    """Result of :func:`validate_bag`.

    errors / warnings: human-readable findings; message_count: messages in the MCAP;
    topic_counts: messages per topic; chunk_count: MCAP chunks; decoded: messages decoded.
    """

    path: str
    errors: tuple = ()
    warnings: tuple = ()
    message_count: int = 0
    topic_counts: dict = field(default_factory=dict)
    chunk_count: int = 0
    decoded: int = 0

    @property
    def ok(self) -> bool:
        return not self.errors

    def raise_if_failed(self) -> 'ValidationReport':
        """Raise a :class:`BagError` listing the errors, else return self."""
        if self.errors:
            raise BagError(f'bag {self.path} failed validation:\n  ' + '\n  '.join(self.errors))
        return self

    def __str__(self) -> str:
        lines = [f'bag {self.path}: {"OK" if self.ok else "FAILED"}: {self.message_count} '
                 f'messages, {len(self.topic_counts)} topics, {self.chunk_count} chunks, '
                 f'{self.decoded} decoded']
        lines += [f'  {t}: {n}' for t, n in sorted(self.topic_counts.items())]
        lines += [f'  ERROR: {e}' for e in self.errors]
        lines += [f'  warning: {w}' for w in self.warnings]
        return '\n'.join(lines)


def _check_footer(raw: bytes, errors: list, warnings: list) -> None:
    if len(raw) < 2 * len(_MAGIC) + 29 or raw[:8] != _MAGIC or raw[-8:] != _MAGIC:
        errors.append('MCAP magic missing at start or end (truncated or not an MCAP file)')
        return
    footer = raw[-8 - 29:-8]
    op, length = footer[0], struct.unpack_from('<Q', footer, 1)[0]
    if op != 0x02 or length != 20:
        errors.append('MCAP footer record malformed')
        return
    summary_start, _offsets_start, crc = struct.unpack_from('<QQI', footer, 9)
    if summary_start == 0:
        errors.append('MCAP file has no summary section')
        return
    if crc == 0:
        warnings.append('summary CRC not written')
    elif zlib.crc32(raw[summary_start:len(raw) - 8 - 4]) != crc:
        errors.append('summary section CRC mismatch')


def _check_profile(recs: McapRecords, errors: list) -> None:
    """The ros2 profile of the header and the schemas."""
    if recs.header is None:
        errors.append('no MCAP header')
    elif recs.header.profile != 'ros2':
        errors.append(f'header profile {recs.header.profile!r}, expected ros2')
    for s in recs.schemas.values():
        if s.encoding != 'ros2msg':
            errors.append(f'schema {s.name}: encoding {s.encoding!r}, expected ros2msg')
        if not _TYPE_RE.match(s.name):
            errors.append(f'schema name {s.name!r} is not pkg/msg/Type')
        if not s.data:
            errors.append(f'schema {s.name} has no message definition')


def _check_type_hash(c: Channel, schemas: dict[int, Schema], errors: list,
                     warnings: list) -> None:
    """The channel's topic_type_hash: well formed and equal to the installed type's."""
    where = f'channel {c.topic}'
    h = c.metadata.get('topic_type_hash', '')
    if not _HASH_RE.match(h):
        errors.append(f'{where}: topic_type_hash {h!r} is not RIHS01_<64 hex>')
    elif c.schema_id in schemas:
        try:
            local = type_hash(schemas[c.schema_id].name)
            if local != h:
                errors.append(f'{where}: topic_type_hash {h} differs from the installed '
                              f'{schemas[c.schema_id].name} hash {local}')
        except BagError:
            warnings.append(f'{where}: type {schemas[c.schema_id].name} not installed; '
                            'hash not checked')


def _check_channels(recs: McapRecords, errors: list, warnings: list) -> dict[str, tuple]:
    """The channels' encoding, schema, QoS and type hash; returns the QoS by topic."""
    chan_qos: dict[str, tuple] = {}
    for c in recs.channels.values():
        where = f'channel {c.topic}'
        if c.message_encoding != 'cdr':
            errors.append(f'{where}: message encoding {c.message_encoding!r}, expected cdr')
        if c.schema_id not in recs.schemas:
            errors.append(f'{where}: schema id {c.schema_id} undefined')
        if 'offered_qos_profiles' not in c.metadata:
            errors.append(f'{where}: metadata lacks offered_qos_profiles')
        else:
            try:
                chan_qos[c.topic] = parse_qos_profiles(c.metadata['offered_qos_profiles'], where)
            except BagError as exc:
                errors.append(str(exc))
        _check_type_hash(c, recs.schemas, errors, warnings)
    return chan_qos


class _Decoder:
    """Deserializes payloads with rclpy (imported only when decoding) and re-serializes them,
    counting the decoded messages and those whose bytes differ after the round trip."""

    def __init__(self) -> None:
        from rclpy.serialization import deserialize_message, serialize_message
        self._deserialize, self._serialize = deserialize_message, serialize_message
        self.decoded = 0
        self.bad_roundtrip = 0

    def decode(self, m: Message, topic: str, tname: str, errors: list) -> None:
        try:
            obj = self._deserialize(m.data, message_class(tname))
            self.decoded += 1
            if self._serialize(obj) != bytes(m.data):
                self.bad_roundtrip += 1
        except BagError as exc:
            errors.append(f'{topic}: {exc}')
        except Exception as exc:  # noqa: BLE001 - rclpy raises assorted types
            errors.append(f'{topic}: message at {m.log_time} ns does not decode as '
                          f'{tname} ({exc})')


@dataclass(frozen=True)
class _MessageTally:
    """Messages per channel id and per topic, and how many were decoded."""

    per_channel: dict[int, int]
    topic_counts: dict[str, int]
    decoded: int


def _check_messages(recs: McapRecords, decode: bool, errors: list,
                    warnings: list) -> _MessageTally:
    """Messages: defined channel, log times non-decreasing per channel, decoding."""
    per_chan: dict[int, int] = defaultdict(int)
    last: dict[int, int] = {}
    decoder = _Decoder() if decode else None
    for m in recs.messages:
        c = recs.channels.get(m.channel_id)
        if c is None:
            errors.append(f'message on undefined channel id {m.channel_id}')
            continue
        per_chan[m.channel_id] += 1
        if m.channel_id in last and m.log_time < last[m.channel_id]:
            errors.append(f'{c.topic}: log time goes backwards ({last[m.channel_id]} -> '
                          f'{m.log_time} ns)')
        last[m.channel_id] = m.log_time
        if decoder is not None and c.schema_id in recs.schemas:
            decoder.decode(m, c.topic, recs.schemas[c.schema_id].name, errors)
    if decoder is not None and decoder.bad_roundtrip:
        warnings.append(f'{decoder.bad_roundtrip} messages re-serialize to different bytes')
    topic_counts = {c.topic: per_chan.get(cid, 0) for cid, c in recs.channels.items()}
    return _MessageTally(per_chan, topic_counts, decoder.decoded if decoder is not None else 0)


def _check_statistics(recs: McapRecords, per_chan: dict[int, int], errors: list) -> None:
    """The summary statistics against the messages in the file."""
    stats = recs.stats
    if stats is None:
        errors.append('no Statistics record in the summary')
        return
    if stats.message_count != len(recs.messages):
        errors.append(f'statistics message_count {stats.message_count} != '
                      f'{len(recs.messages)} messages in file')
    for cid, n in per_chan.items():
        if stats.channel_message_counts.get(cid, 0) != n:
            errors.append(f'statistics count of {recs.channels[cid].topic} '
                          f'{stats.channel_message_counts.get(cid, 0)} != {n}')


def _check_metadata_topic(name: str, tm: dict, c: Channel, schemas: dict[int, Schema],
                          chan_qos: dict[str, tuple], errors: list) -> None:
    """One metadata.yaml topic entry (``tm``) against its MCAP channel ``c``."""
    if c.schema_id in schemas and tm.get('type') != schemas[c.schema_id].name:
        errors.append(f'metadata.yaml type of {name} {tm.get("type")} != schema '
                      f'{schemas[c.schema_id].name}')
    if tm.get('serialization_format') != 'cdr':
        errors.append(f'metadata.yaml serialization_format of {name} is not cdr')
    if tm.get('type_description_hash') != c.metadata.get('topic_type_hash'):
        errors.append(f'metadata.yaml type_description_hash of {name} != channel '
                      'topic_type_hash')
    try:
        if name in chan_qos and parse_qos_profiles(tm.get('offered_qos_profiles'),
                                                   name) != chan_qos[name]:
            errors.append(f'metadata.yaml offered_qos_profiles of {name} != channel QoS')
    except BagError as exc:
        errors.append(f'metadata.yaml: {exc}')


def _check_metadata_topics(info: dict, recs: McapRecords, topic_counts: dict[str, int],
                           chan_qos: dict[str, tuple], errors: list) -> None:
    """metadata.yaml message counts, topics, types, type hashes and QoS vs the MCAP."""
    if info.get('message_count') != len(recs.messages):
        errors.append(f'metadata.yaml message_count {info.get("message_count")} != '
                      f'{len(recs.messages)} in MCAP')
    by_topic = {c.topic: c for c in recs.channels.values()}
    meta_topics = {}
    for entry in info.get('topics_with_message_count') or []:
        tm = (entry or {}).get('topic_metadata') or {}
        meta_topics[tm.get('name')] = (tm, entry.get('message_count'))
    if set(meta_topics) != set(by_topic):
        errors.append(f'metadata.yaml topics {sorted(map(str, meta_topics))} != MCAP channels '
                      f'{sorted(by_topic)}')
    for name, (tm, count) in meta_topics.items():
        c = by_topic.get(name)
        if c is None:
            continue
        if count != topic_counts.get(name):
            errors.append(f'metadata.yaml count of {name} {count} != {topic_counts.get(name)} '
                          'in MCAP')
        _check_metadata_topic(name, tm, c, recs.schemas, chan_qos, errors)


def _check_metadata_times(info: dict, messages: tuple[Message, ...], errors: list) -> None:
    """metadata.yaml starting_time and duration from the log times."""
    if not messages:
        return
    t0 = min(m.log_time for m in messages)
    t1 = max(m.log_time for m in messages)
    st = (info.get('starting_time') or {}).get('nanoseconds_since_epoch')
    du = (info.get('duration') or {}).get('nanoseconds')
    if st != t0:
        errors.append(f'metadata.yaml starting_time {st} != first log time {t0}')
    if du != t1 - t0:
        errors.append(f'metadata.yaml duration {du} != {t1 - t0} ns')


def _check_metadata_files(info: dict, files: list, n_messages: int, errors: list,
                          warnings: list) -> None:
    """metadata.yaml files[] vs relative_file_paths and the MCAP; keys Jazzy writes."""
    fl = info.get('files')
    if fl is not None:
        if [f.get('path') for f in fl] != list(files):
            errors.append('metadata.yaml files[].path != relative_file_paths')
        elif sum(int(f.get('message_count', 0)) for f in fl) != n_messages:
            errors.append('metadata.yaml files[].message_count != MCAP message count')
    for key in ('compression_format', 'compression_mode', 'ros_distro', 'custom_data'):
        if key not in info:
            warnings.append(f'metadata.yaml lacks {key}')
    if info.get('compression_format') not in ('', None):
        warnings.append(f'compression_format {info["compression_format"]!r} (file compression)')


def _check_rosbag2_record(metadata_records: dict[str, dict], n_messages: int, errors: list,
                          warnings: list) -> None:
    """The ``rosbag2`` metadata record: present, YAML, the same message count."""
    rb = metadata_records.get('rosbag2')
    if rb is None:
        warnings.append('no rosbag2 metadata record in the MCAP')
        return
    try:
        sm = yaml.safe_load(rb.get('serialized_metadata', '')) or {}
        if sm.get('message_count') != n_messages:
            errors.append('rosbag2 metadata record message_count disagrees with the MCAP')
    except yaml.YAMLError as exc:
        errors.append(f'rosbag2 metadata record is not YAML ({exc})')


def validate_bag(path: str | os.PathLike, decode: bool = True) -> ValidationReport:
    """Validate the bag directory ``path`` (see module doc); never raises for a bad bag."""
    errors: list[str] = []
    warnings: list[str] = []
    try:
        bag_dir, info = resolve_bag(path)
    except BagError as exc:
        return ValidationReport(str(path), (str(exc),))
    rep = dict(path=str(bag_dir))
    if info.get('version') != METADATA_VERSION:
        warnings.append(f'metadata version {info.get("version")} (Jazzy writes '
                        f'{METADATA_VERSION})')
    files = info.get('relative_file_paths') or []
    if len(files) != 1:
        return ValidationReport(errors=(f'expected one storage file, found {files}',), **rep)
    mcap_path = bag_dir / files[0]
    try:
        raw = mcap_path.read_bytes()
    except OSError as exc:
        return ValidationReport(errors=(f'cannot read {mcap_path}: {exc}',), **rep)
    _check_footer(raw, errors, warnings)
    recs = scan_records(mcap_path, errors, warnings)
    _check_profile(recs, errors)
    chan_qos = _check_channels(recs, errors, warnings)
    tally = _check_messages(recs, decode, errors, warnings)
    _check_statistics(recs, tally.per_channel, errors)
    _check_metadata_topics(info, recs, tally.topic_counts, chan_qos, errors)
    _check_metadata_times(info, recs.messages, errors)
    _check_metadata_files(info, files, len(recs.messages), errors, warnings)
    _check_rosbag2_record(recs.metadata_records, len(recs.messages), errors, warnings)
    return ValidationReport(errors=tuple(errors), warnings=tuple(warnings),
                            message_count=len(recs.messages), topic_counts=tally.topic_counts,
                            chunk_count=recs.chunks, decoded=tally.decoded, **rep)


def main(argv: list[str]) -> int:
    """``python -m slq_mpc.bags.validate BAG...``: print reports; exit 1 if any fails."""
    rc = 0
    for p in argv:
        r = validate_bag(Path(p))
        print(r)
        rc |= 0 if r.ok else 1
    return rc


if __name__ == '__main__':
    import sys
    sys.exit(main(sys.argv[1:]))
