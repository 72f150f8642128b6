"""rosbags' rosbag2 writer with the metadata rosbag2 (Jazzy) itself writes.

``rosbags.rosbag2.Writer`` writes the rosbag2 layout but differs from ``ros2 bag record``
in two places, both fixed here by subclassing its storage plugins:

* MCAP channels carry only ``offered_qos_profiles``; rosbag2's MCAP storage (Jazzy) also
  writes ``topic_type_hash`` (the RIHS01 type-description hash of the topic's type),
  which readers use to tell definitions apart;
* ``ros_distro`` is ``rosbags`` in ``metadata.yaml``, in the ``rosbag2`` metadata record
  of the MCAP file (``serialized_metadata``) and in the sqlite3 ``schema`` table; rosbag2
  writes the distribution (``$ROS_DISTRO``), here :func:`ros_distro`.

Built on rosbags 0.11 (requirements/python.txt pins it); tests/unit/test_bag_formats.py
reads the result back with rosbags and with the mcap library.
"""
import io
import os
import re

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_string
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

#: The distribution this stack is built for (used when ``$ROS_DISTRO`` is unset, as with
#: the pip wheels).
DEFAULT_ROS_DISTRO = "jazzy"
_DISTRO_LINE = re.compile(r"^(\s*ros_distro:\s*)rosbags\s*$", re.M)


def ros_distro():
    """``$ROS_DISTRO``, else :data:`DEFAULT_ROS_DISTRO`."""
    return os.environ.get("ROS_DISTRO") or DEFAULT_ROS_DISTRO


def with_ros_distro(yaml_text, distro=None):
    """rosbag2 metadata YAML with its ``ros_distro: rosbags`` line set to the distribution."""
    return _DISTRO_LINE.sub(lambda m: m.group(1) + (distro or ros_distro()), yaml_text, count=1)


class McapStorage(McapWriter):
    """rosbags' MCAP storage, writing ``topic_type_hash`` and the real ``ros_distro``."""

    def add_connection(self, connection, offered_qos_profiles):
        """Add a channel whose metadata holds the QoS profiles and the type hash."""
        metadata = io.BytesIO()
        # a map of strings, keys in ascending order (as rosbag2's std::map writes them)
        for key, value in (("offered_qos_profiles", offered_qos_profiles),
                           ("topic_type_hash", connection.digest or "")):
            write_string(metadata, key)
            write_string(metadata, value)
        self.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                     connection.ext.serialization_format, metadata.getvalue()))
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)

    def close(self, version, metadata):
        """Write the index and the ``rosbag2`` metadata record (``ros_distro`` fixed)."""
        super().close(version, with_ros_distro(metadata))


class Sqlite3Storage(Sqlite3Writer):
    """rosbags' sqlite3 storage, with the real ``ros_distro`` in ``schema`` and ``metadata``."""

    def close(self, version, metadata):
        """Record the distribution, then commit and close the database."""
        self.cursor.execute("UPDATE schema SET ros_distro = ?", (ros_distro(),))
        super().close(version, with_ros_distro(metadata))


class Rosbag2Writer(Writer):
    """``rosbags.rosbag2.Writer`` with :class:`McapStorage` / :class:`Sqlite3Storage`.

    ``metadata.yaml`` names the real distribution too.
    """

    STORAGE_PLUGINS = {StoragePlugin.MCAP: McapStorage, StoragePlugin.SQLITE3: Sqlite3Storage}

    def close(self):
        """Close the storage and write ``metadata.yaml`` (replaced atomically)."""
        super().close()
        text = self.metapath.read_text()
        fixed = with_ros_distro(text)
        if fixed != text:
            tmp = self.metapath.with_name(self.metapath.name + ".tmp")
            tmp.write_text(fixed)
            os.replace(tmp, self.metapath)
