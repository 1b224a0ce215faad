"""rosbag2 files (MCAP) with the rosbags library; rcas_msgs registered from its own .msg files.

Messages are built and decoded with the real rclpy message classes
(rclpy.serialization), so a bag holds exactly the CDR that ``ros2 bag record``
would; rosbags provides the container, the schemas and the type hashes.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from rcas_common.paths import share_file


class BagError(RuntimeError):
    """A bag that cannot be written or read as asked."""


def msgs_dir() -> Path:
    """The installed share/rcas_msgs/msg (the source tree as a fallback)."""
    return share_file('rcas_msgs', 'msg')


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """ROS 2 Jazzy types plus every rcas_msgs type, read from the .msg files."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    files = sorted(msgs_dir().glob('*.msg'))
    if not files:
        raise BagError(f'no .msg files in {msgs_dir()}: is rcas_msgs built?')
    for f in files:
        types.update(get_types_from_msg(f.read_text(encoding='utf-8'), f'rcas_msgs/msg/{f.stem}'))
    store.register(types)
    return store


def message_class(msgtype: str) -> type:
    """The rclpy class of 'pkg/msg/Name'."""
    pkg, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def type_name(msg: Any) -> str:
    """'pkg/msg/Name' of a message or a message class."""
    cls = msg if isinstance(msg, type) else type(msg)
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


@dataclass(frozen=True)
class BagMessage:
    topic: str
    t_ns: int
    msgtype: str
    raw: bytes

    def decode(self) -> Any:
        return deserialize_message(self.raw, message_class(self.msgtype))


def write_bag(path: str | Path, messages: Iterable[tuple[str, int, Any]]) -> int:
    """Write (topic, t_ns, rclpy message or BagMessage) tuples to a new MCAP bag.

    Returns:
        The number of messages written.
    """
    path = Path(path)
    if path.exists():
        import shutil

        shutil.rmtree(path)
    store = typestore()
    count = 0
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections: dict[str, Any] = {}
        for topic, t_ns, msg in messages:
            if isinstance(msg, BagMessage):
                msgtype, raw = msg.msgtype, msg.raw
            else:
                msgtype, raw = type_name(msg), serialize_message(msg)
            conn = connections.get(topic)
            if conn is None:
                conn = connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
            elif conn.msgtype != msgtype:
                raise BagError(f'topic {topic}: {msgtype} after {conn.msgtype}')
            writer.write(conn, int(t_ns), raw)
            count += 1
    return count


def read_bag(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Messages of a bag in log-time order."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'no bag at {path}')
    with Reader(path) as reader:
        wanted = set(topics) if topics is not None else None
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for conn, t_ns, raw in reader.messages(connections=conns):
            yield BagMessage(conn.topic, t_ns, conn.msgtype, bytes(raw))


def decode_by_topic(messages: Iterable[BagMessage]) -> dict[str, list[Any]]:
    """Decoded messages by topic, in their order."""
    out: dict[str, list[Any]] = {}
    for m in messages:
        out.setdefault(m.topic, []).append(m.decode())
    return out


def read_decoded(path: str | Path, topics: Iterable[str] | None = None) -> dict[str, list[Any]]:
    """Decoded messages of a bag by topic."""
    return decode_by_topic(read_bag(path, topics))
