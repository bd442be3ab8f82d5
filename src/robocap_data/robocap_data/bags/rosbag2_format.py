"""Bags exactly as rosbag2 Jazzy writes them, on top of the `rosbags` writer.

`rosbags` writes valid rosbag2 bags, but not byte for byte what Jazzy's own writer does: its metadata says
`ros_distro: rosbags`, and its MCAP channels carry no `topic_type_hash`, from which Jazzy's MCAP reader takes the
type hashes. `JazzyWriter` differs from rosbags' Writer in exactly that:

- metadata.yaml (and the MCAP file's `rosbag2` metadata record, `serialized_metadata`) in the field order of
  rosbag2's emitter (rosbag2_storage yaml.hpp, version 9), `ros_distro` from $ROS_DISTRO or "jazzy";
- each MCAP channel's metadata holds `offered_qos_profiles` and `topic_type_hash` (RIHS01, as rosbag2_storage_mcap
  writes them).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any, Final

import yaml
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_string

if TYPE_CHECKING:
    from rosbags.interfaces import Connection

ROS_DISTRO: Final[str] = "jazzy"
METADATA_FIELDS: Final[tuple[str, ...]] = (
    "version", "storage_identifier", "duration", "starting_time", "message_count", "topics_with_message_count",
    "compression_format", "compression_mode", "relative_file_paths", "files", "custom_data", "ros_distro",
)
"""rosbag2_bagfile_information's fields in the order rosbag2 Jazzy's emitter writes them (yaml.hpp)."""
TOPIC_METADATA_FIELDS: Final[tuple[str, ...]] = (
    "name", "type", "serialization_format", "offered_qos_profiles", "type_description_hash",
)
FILE_FIELDS: Final[tuple[str, ...]] = ("path", "starting_time", "duration", "message_count")


class _JazzyMcapWriter(McapWriter):
    """rosbags' MCAP storage, with rosbag2_storage_mcap's channel metadata (QoS profiles and the type hash)."""

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        from io import BytesIO

        metadata = BytesIO()
        for key, value in (("offered_qos_profiles", offered_qos_profiles), ("topic_type_hash", connection.digest)):
            write_string(metadata, key)
            write_string(metadata, value)
        ext: Any = connection.ext
        self.channels.append(Channel(connection.id, connection.msgtype, connection.topic, ext.serialization_format,
                                     metadata.getvalue()))
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)


def _yaml_text(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)  # (rosbag2's field order kept)


class JazzyWriter(Writer):
    """A rosbags Writer whose bags match rosbag2 Jazzy's (see the module docstring). Version 9, MCAP or sqlite3."""

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _JazzyMcapWriter}  # noqa: RUF012

    def bagfile_information(self, file_name: str) -> dict[str, Any]:
        """metadata.yaml's rosbag2_bagfile_information, in rosbag2's field order."""
        duration = max(0, self.max_timestamp - self.min_timestamp)
        start = self.min_timestamp if self.connections and sum(self.counts.values()) else 0
        count = sum(self.counts.values())
        assert self.storage_plugin is not None
        info = {
            "version": self.version,
            "storage_identifier": self.storage_plugin.name.lower(),
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": c.topic, "type": c.msgtype,
                                    "serialization_format": c.ext.serialization_format,  # type: ignore[union-attr]
                                    "offered_qos_profiles": dump_qos_v9(c.ext.offered_qos_profiles),  # type: ignore[union-attr]
                                    "type_description_hash": c.digest},
                 "message_count": self.counts[c.id]}
                for c in self.connections
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [file_name],
            "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": self.custom_data or None,
            "ros_distro": os.environ.get("ROS_DISTRO") or ROS_DISTRO,
        }
        assert tuple(info) == METADATA_FIELDS
        return info

    def close(self) -> None:
        """Close the storage (the MCAP file gets the serialized metadata record) and write metadata.yaml."""
        assert self.storage is not None
        if self.compression_mode != CompressionMode.NONE:
            raise NotImplementedError("JazzyWriter writes uncompressed bags only")
        info = self.bagfile_information(self.storage.path.name)  # type: ignore[attr-defined]
        self.storage.close(self.version, _yaml_text(info).strip())
        self.storage = None
        tmp = self.metapath.with_suffix(".yaml.tmp")
        tmp.write_text(_yaml_text({"rosbag2_bagfile_information": info}), "utf8")
        tmp.replace(self.metapath)
