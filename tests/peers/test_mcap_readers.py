"""A `fountain simulate -o` recording, with each chunk codec (`--compression zstd|lz4|none`),
read by the Python `mcap` reader with mcap-ros2-support and by rosbags' AnyReader: both
decode /fountain/points (fields, width, positions equal to `fountain simulate --positions`
for that step) and /fountain/density, and the chunks say the codec asked for."""

import os
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

FOUNTAIN = os.environ["FOUNTAIN_BIN"]
STEPS = 6


def run(*args):
    subprocess.run([FOUNTAIN, *args], check=True, timeout=300)


def positions(cloud_bytes, n):
    # x, y, z are the first three floats of each 32-byte point.
    return [struct.unpack_from("<3f", cloud_bytes, 32 * i) for i in range(n)]


@pytest.mark.parametrize("codec", ["zstd", "lz4", "none"])
def test_both_readers_decode_points_and_density(tmp_path: Path, codec):
    rec, pos = tmp_path / "r.mcap", tmp_path / "p.bin"
    run("simulate", "--scene", "config/small.toml", "--steps", str(STEPS), "--quiet",
        "-o", str(rec), "--positions", str(pos), "--compression", codec)
    raw = pos.read_bytes()
    n = len(raw) // 12
    want = [struct.unpack_from("<3f", raw, 12 * i) for i in range(n)]

    # mcap + mcap-ros2-support: decodes with the recorded ros2msg schema text.
    with open(rec, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        chunks = reader.get_summary().chunk_indexes
        assert chunks and {c.compression for c in chunks} == {"" if codec == "none" else codec}
        clouds, densities = [], []
        for schema, channel, message, msg in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            assert "offered_qos_profiles" in channel.metadata
            if channel.topic == "/fountain/points":
                clouds.append(msg)
            elif channel.topic == "/fountain/density":
                densities.append(msg)
    assert len(clouds) == STEPS and len(densities) == STEPS
    last = clouds[-1]
    assert [f.name for f in last.fields] == ["x", "y", "z", "density", "vx", "vy", "vz", "rgb"]
    assert last.width == n and last.point_step == 32
    assert positions(bytes(last.data), n) == want
    # The diagnostics count steps from 0.
    assert densities[-1].step == STEPS - 1 and densities[-1].particle_count == n
    assert densities[-1].mean_density > 0

    # rosbags: its own typestore for the standard types, the recorded text for fountain_msgs.
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([rec], default_typestore=store) as r:
        conns = {c.topic: c for c in r.connections}
        assert conns["/fountain/points"].msgtype == "sensor_msgs/msg/PointCloud2"
        pts = [r.deserialize(raw_, c.msgtype) for c, _, raw_ in
               r.messages(connections=[conns["/fountain/points"]])]
        den = [r.deserialize(raw_, c.msgtype) for c, _, raw_ in
               r.messages(connections=[conns["/fountain/density"]])]
    assert len(pts) == STEPS and len(den) == STEPS
    assert pts[-1].width == n
    assert positions(pts[-1].data.tobytes(), n) == want
    assert den[-1].step == STEPS - 1


if __name__ == "__main__":
    sys.exit(subprocess.call([sys.executable, "-m", "pytest", "-q", __file__]))
