"""One linear scan of every record of an MCAP file, chunks opened, CRCs checked:
``scan_records(path, errors, warnings) -> McapRecords`` (used by
:func:`slq_mpc.bags.validate.validate_bag`)."""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, DataEnd, Header, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader, breakup_chunk


@dataclass(frozen=True)
class McapRecords:
    """The records of one linear scan of an MCAP file (chunks opened): the header, schemas
    and channels by id, messages in file order, the summary statistics, metadata records
    by name, the number of chunks and whether a DataEnd record was seen."""

    header: Header | None
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    messages: tuple[Message, ...]
    stats: Statistics | None
    metadata_records: dict[str, dict]
    chunks: int
    saw_data_end: bool


class RecordScan:
    """Collects the records of an MCAP stream, opening chunks with CRC checks; missing CRCs
    are appended to ``warnings``."""

    def __init__(self, warnings: list[str]) -> None:
        self.warnings = warnings
        self.header: Header | None = None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.messages: list[Message] = []
        self.stats: Statistics | None = None
        self.metadata_records: dict[str, dict] = {}
        self.chunks = 0
        self.saw_data_end = False

    def handle(self, rec) -> None:
        """Take one record (a chunk's records recursively)."""
        if isinstance(rec, Header):
            self.header = rec
        elif isinstance(rec, Schema):
            self.schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            self.channels[rec.id] = rec
        elif isinstance(rec, Message):
            self.messages.append(rec)
        elif isinstance(rec, Chunk):
            self.chunks += 1
            if rec.uncompressed_crc == 0:
                self.warnings.append(f'chunk {self.chunks} has no CRC')
            for inner in breakup_chunk(rec, validate_crc=True):
                self.handle(inner)
        elif isinstance(rec, Statistics):
            self.stats = rec
        elif isinstance(rec, Metadata):
            self.metadata_records[rec.name] = dict(rec.metadata)
        elif isinstance(rec, DataEnd):
            self.saw_data_end = True
            if rec.data_section_crc == 0:
                self.warnings.append('data section CRC not written')

    def records(self) -> McapRecords:
        """What was collected so far."""
        return McapRecords(self.header, self.schemas, self.channels, tuple(self.messages),
                           self.stats, self.metadata_records, self.chunks, self.saw_data_end)


def scan_records(mcap_path: Path, errors: list, warnings: list) -> McapRecords:
    """Linear scan of every record with CRC checks; what was read before an error is kept."""
    scan = RecordScan(warnings)
    try:
        with open(mcap_path, 'rb') as fh:
            for rec in StreamReader(fh, emit_chunks=True, validate_crcs=True).records:
                scan.handle(rec)
    except (McapError, ValueError, struct.error, EOFError, OSError) as exc:
        errors.append(f'{mcap_path.name}: unreadable record stream ({type(exc).__name__}: '
                      f'{exc})')
    if not scan.saw_data_end and not errors:
        errors.append('no DataEnd record (truncated)')
    return scan.records()
