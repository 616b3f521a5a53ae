"""Test-session setup shared by every test.

ROS tests talk over DDS. Each pytest session takes a ROS_DOMAIN_ID of its own (unless the caller
already set one, as .ci/run does) and limits discovery to this machine, so that parallel test
runs on one host never see each other's topics (docs/performance.md: 136 of 137 messages
crossed between two processes on the default domain).
"""

from __future__ import annotations

import os
from pathlib import Path
import random
import sys

import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

if "ROS_DOMAIN_ID" not in os.environ:
    # 1..101 stays clear of 0 (the default every stray node uses) and of the high IDs whose
    # port numbers can collide with the ephemeral range.
    os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 101))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


@pytest.fixture(scope="session")
def repo() -> Path:
    """Return the repository root."""
    return REPO


@pytest.fixture(scope="session")
def profiles_file(repo: Path) -> Path:
    """Return the shipped perturbation profiles."""
    return repo / "config" / "perturbations.yaml"


@pytest.fixture(scope="session")
def ros_context():
    """Initialise rclpy once in the test process (pytest keeps its own Ctrl-C handling)."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.signals import SignalHandlerOptions
    if not rclpy.ok():
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    yield rclpy
    rclpy.try_shutdown()


# -- bags in the shapes that rosbag2 and other tools write ---------------------------------------
#
# No `ros2` CLI here: `ros2 bag record -s mcap` writes MCAP through the mcap library (C++), so its
# shapes are made with the mcap library's Python writer (ros2 profile, ros2msg schemas, cdr
# messages, chunk CRCs, message indexes, statistics) plus the metadata.yaml rosbag2 writes on a
# clean shutdown; rosbags' Writer makes its own shapes, including SQLite3.

Msg = tuple  # (topic, msgtype, log_time_ns, raw CDR)

QOS = """- history: 3
  depth: 0
  reliability: 1
  durability: 2
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: 1
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false"""


@pytest.fixture(scope="session")
def typestore():
    """Return rosbags' ROS 2 Jazzy types."""
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture(scope="session")
def sample_messages(repo: Path) -> list[Msg]:
    """Return every message of the sample trial bags/small_backward, in log-time order.

    As (topic, msgtype, log_time_ns, raw CDR); equal log times in file order.
    """
    from rosbags.rosbag2 import Reader
    with Reader(repo / "bags" / "small_backward") as reader:
        msgs = [(c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in reader.messages()]
    return sorted(msgs, key=lambda m: m[2])


def _write_mcap_file(path: Path, messages, typestore, *, compression: str = "zstd",
                     chunk_size: int = 768 * 1024, chunked: bool = True, crcs: bool = True,
                     profile: str = "ros2", qos: bool = True, compress_payloads: bool = False,
                     metadata_record: str = "") -> None:
    """Write one MCAP file with the mcap library, as ROS 2 recordings are written.

    With ``qos`` as rosbag2's MCAP storage plugin writes it, without as Foxglove and the mcap
    CLI do.
    """
    import zstandard
    from mcap.writer import CompressionType, Writer
    kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}
    zc = zstandard.ZstdCompressor()
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=kinds[compression],
                   use_chunking=chunked, enable_crcs=crcs)
        w.start(profile=profile, library="mcap python (test)")
        schemas, channels = {}, {}
        for topic, msgtype, log_time, raw in messages:
            if msgtype not in schemas:
                text = typestore.generate_msgdef(msgtype, ros_version=2)[0]
                schemas[msgtype] = w.register_schema(msgtype, "ros2msg", text.encode())
            if topic not in channels:
                meta = {"offered_qos_profiles": QOS} if qos else {}
                channels[topic] = w.register_channel(topic, "cdr", schemas[msgtype], meta)
            w.add_message(channels[topic], log_time=log_time, publish_time=log_time,
                          data=zc.compress(raw) if compress_payloads else raw)
        if metadata_record:
            w.add_metadata("rosbag2", {"serialized_metadata": metadata_record})
        w.finish()


def _rosbag2_metadata(files: list[tuple[str, list]], messages, compression_mode: str) -> dict:
    """Return metadata.yaml as rosbag2 (Jazzy, version 9) writes it."""
    def span(msgs):
        return {"starting_time": {"nanoseconds_since_epoch": min(m[2] for m in msgs)},
                "duration": {"nanoseconds": max(m[2] for m in msgs) - min(m[2] for m in msgs)}}
    topics: dict[str, list] = {}
    for topic, msgtype, _, _ in messages:
        topics.setdefault(topic, [msgtype, 0])[1] += 1
    return {"rosbag2_bagfile_information": {
        "version": 9, "storage_identifier": "mcap", **span(messages),
        "message_count": len(messages),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t, "type": mt, "serialization_format": "cdr",
                                "offered_qos_profiles": QOS, "type_description_hash": ""},
             "message_count": n} for t, (mt, n) in topics.items()],
        "compression_format": "zstd" if compression_mode != "none" else "",
        "compression_mode": compression_mode.upper() if compression_mode != "none" else "",
        "relative_file_paths": [name for name, _ in files],
        "files": [{"path": name, **span(msgs), "message_count": len(msgs)}
                  for name, msgs in files],
        "custom_data": None, "ros_distro": "jazzy"}}


@pytest.fixture(scope="session")
def write_rosbag2(typestore):
    """Return a function that writes a bag directory as ``ros2 bag record -s mcap`` does.

    ``write(path, messages, ...)`` writes ``split`` files ``<name>_<i>.mcap`` (consecutive in
    time), compression mode ``none``/``file`` (each file zstd-compressed to ``.mcap.zstd``)/
    ``message`` (each payload zstd-compressed), chunk compression ``zstd``/``lz4``/``""``, and
    metadata.yaml (unless ``metadata=False``, as after a crash). It returns the directory.
    """
    import yaml
    import zstandard

    def write(path: Path, messages, *, split: int = 1, compression_mode: str = "none",
              chunk_compression: str = "zstd", metadata: bool = True, **mcap_options) -> Path:
        path.mkdir(parents=True)
        per = -(-len(messages) // split)
        parts = [messages[k * per:(k + 1) * per] for k in range(split)]
        files = []
        for k, part in enumerate(parts):
            name = f"{path.name}_{k}.mcap"
            _write_mcap_file(path / name, part, typestore, compression=chunk_compression,
                             compress_payloads=compression_mode == "message", **mcap_options)
            if compression_mode == "file":
                data = (path / name).read_bytes()
                (path / (name + ".zstd")).write_bytes(zstandard.ZstdCompressor().compress(data))
                (path / name).unlink()
                name += ".zstd"
            files.append((name, part))
        if metadata:
            text = yaml.safe_dump(_rosbag2_metadata(files, messages, compression_mode))
            (path / "metadata.yaml").write_text(text)
        return path

    return write


@pytest.fixture(scope="session")
def write_mcap(typestore):
    """Return a function that writes one bare MCAP file with the mcap library.

    ``write(path, messages, **options)``; options: compression ``zstd``/``lz4``/``""``,
    chunk_size, chunked, crcs, profile, qos. It returns the file.
    """
    def write(path: Path, messages, **options) -> Path:
        _write_mcap_file(path, messages, typestore, **options)
        return path

    return write


@pytest.fixture(scope="session")
def write_rosbags(typestore):
    """Return a function that writes a bag with rosbags' Writer.

    ``write(path, messages, storage=..., compression_mode=...)``: storage ``mcap``/``sqlite3``,
    compression mode ``none``/``file``/``message``/``storage`` (zstd chunks). It returns the
    bag directory.
    """
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    def write(path: Path, messages, *, storage: str = "mcap",
              compression_mode: str = "none") -> Path:
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=9, storage_plugin=plugin)
        if compression_mode != "none":
            writer.set_compression(CompressionMode[compression_mode.upper()],
                                   CompressionFormat.ZSTD)
        with writer:
            conns = {}
            for topic, msgtype, log_time, raw in messages:
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
                writer.write(conns[topic], log_time, raw)
        return path

    return write


@pytest.fixture(scope="session")
def mcap_messages():
    """Return a function giving what mcap's own non-seeking reader gets from an MCAP file.

    Read front to back, as (topic, log_time_ns, data), sorted by log time (stable); what comes
    before an error (a cut file) counts.
    """
    from mcap.reader import NonSeekingReader

    def read(path: Path) -> list[tuple[str, int, bytes]]:
        out = []
        with open(path, "rb") as f:
            try:
                for _, channel, msg in NonSeekingReader(f).iter_messages(log_time_order=False):
                    out.append((channel.topic, msg.log_time, bytes(msg.data)))
            except Exception:  # EndOfFile on a cut file
                pass
        return sorted(out, key=lambda m: m[1])

    return read


@pytest.fixture(scope="session")
def mcap_layout():
    """Return a function giving the records of an MCAP file, to place damage.

    As mcap's stream reader finds them in the data and summary sections: [(offset, record)],
    chunks not broken up.
    """
    from mcap.stream_reader import StreamReader

    def layout(path: Path) -> list:
        out = []
        with open(path, "rb") as f:
            f.read(8)                                   # the magic
            records = StreamReader(f, skip_magic=True, emit_chunks=True).records
            pos = f.tell()
            try:
                for record in records:                  # the reader reads straight from f
                    out.append((pos, record))
                    pos = f.tell()
            except Exception:  # a cut file: the records before the cut
                pass
        return out

    return layout
