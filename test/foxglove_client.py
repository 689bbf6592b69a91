"""A small client of the Foxglove WebSocket protocol for the live view's tests: advertised
channels, subscriptions, and the messages decoded from the wire (protobuf with the schema
the server advertises, or JSON).

foxglove-sdk 0.30 servers speak the subprotocol ``foxglove.sdk.v1`` (the ``foxglove.websocket.v1``
framing: JSON control messages, binary data frames ``0x01 | subscription u32 | log time u64 |
payload``, time frames ``0x02 | u64``) and reject a handshake offering only
``foxglove.websocket.v1``; the client offers both."""
from __future__ import annotations

import base64
import contextlib
import json
import struct
import time
from dataclasses import dataclass

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.sync.client import connect

SUBPROTOCOLS = ('foxglove.sdk.v1', 'foxglove.websocket.v1')
OP_MESSAGE_DATA, OP_TIME = 0x01, 0x02


@dataclass
class Received:
    """One decoded message: channel topic, log time [ns] and the message (a protobuf
    message, or a dict for JSON)."""

    topic: str
    log_time: int
    msg: object


def protobuf_class(schema_name: str, schema_b64: str):
    """The message class of ``schema_name`` from a base64 FileDescriptorSet."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(schema_b64))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


class FoxgloveClient:
    """Connects to ``ws://127.0.0.1:port``; use as a context manager."""

    def __init__(self, port: int, timeout_s: float = 10.0):
        self._url, self._timeout_s = f'ws://127.0.0.1:{port}', timeout_s
        self._stack = contextlib.ExitStack()
        self.ws = None
        self.server_info = None
        self.channels: dict[int, dict] = {}
        self._decoders: dict[int, object] = {}
        self._subs: dict[int, int] = {}        # subscription id -> channel id
        self.times: list[int] = []

    def __enter__(self) -> 'FoxgloveClient':
        self.ws = self._stack.enter_context(connect(
            self._url, subprotocols=list(SUBPROTOCOLS), open_timeout=self._timeout_s,
            max_size=None))
        return self

    def __exit__(self, *exc) -> None:
        self._stack.close()

    @property
    def subprotocol(self) -> str | None:
        return self.ws.subprotocol

    def topics(self) -> dict[str, dict]:
        return {c['topic']: c for c in self.channels.values()}

    def _control(self, text: str) -> None:
        op = json.loads(text)
        if op['op'] == 'serverInfo':
            self.server_info = op
        elif op['op'] == 'advertise':
            for ch in op['channels']:
                self.channels[ch['id']] = ch
        elif op['op'] == 'unadvertise':
            for cid in op['channelIds']:
                self.channels.pop(cid, None)

    def _decode(self, channel_id: int, payload: bytes):
        ch = self.channels[channel_id]
        if ch['encoding'] == 'json':
            return json.loads(payload)
        if channel_id not in self._decoders:
            self._decoders[channel_id] = protobuf_class(ch['schemaName'], ch['schema'])
        return self._decoders[channel_id].FromString(payload)

    def poll(self, timeout_s: float = 0.05) -> list[Received]:
        """Read what arrives within ``timeout_s``: control messages update the state, data
        messages are returned decoded."""
        out = []
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                break
            if isinstance(frame, str):
                self._control(frame)
            elif frame[0] == OP_MESSAGE_DATA:
                sub, log_time = struct.unpack_from('<IQ', frame, 1)
                cid = self._subs[sub]
                out.append(Received(self.channels[cid]['topic'], log_time,
                                    self._decode(cid, frame[13:])))
            elif frame[0] == OP_TIME:
                self.times.append(struct.unpack_from('<Q', frame, 1)[0])
        return out

    def wait_for_topics(self, topics, timeout_s: float = 10.0) -> bool:
        """Until every topic in ``topics`` is advertised."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if set(topics) <= set(self.topics()):
                return True
            self.poll(0.05)
        return set(topics) <= set(self.topics())

    def subscribe(self, topics) -> None:
        """Subscribe to the advertised channels of ``topics``."""
        subs = []
        for topic in topics:
            cid = self.topics()[topic]['id']
            sid = len(self._subs) + 1
            self._subs[sid] = cid
            subs.append({'id': sid, 'channelId': cid})
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))
