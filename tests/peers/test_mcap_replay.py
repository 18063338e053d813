"""`fountain replay` against a real rclpy subscriber (Fast DDS): the recorded outputs arrive,
in order, bit for bit, with the recorded timing scaled by --rate; and a live run whose pump
commands and notes come from rclpy re-simulates bit for bit from its recording."""

import os
import signal
import statistics
import subprocess
import time
from pathlib import Path

import pytest
from fountain_msgs.msg import DensityDiagnostics, Note, PumpCommand
from mcap.reader import make_reader
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2

from conftest import BIN, REPO, SCENE

STEPS = 40
DT = 0.016666667  # small.toml's time.dt


def fountain(*args, timeout=300):
    return subprocess.run(
        [str(BIN), *args], cwd=REPO, capture_output=True, text=True, timeout=timeout
    )


def recorded(path, topic):
    with open(path, "rb") as f:
        return [
            (m.log_time, m.data)
            for _, ch, m in make_reader(f).iter_messages()
            if ch.topic == topic
        ]


@pytest.fixture
def recording(tmp_path_factory):
    rec = tmp_path_factory.mktemp("replay") / "r.mcap"
    r = fountain("simulate", "--scene", str(SCENE), "--steps", str(STEPS), "--quiet",
                 "-o", str(rec))
    assert r.returncode == 0, r.stderr
    return rec


def start_replay(rec, domain, *args):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), RUST_BACKTRACE="0")
    return subprocess.Popen(
        [str(BIN), "replay", str(rec), "--no-iox2", *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def stop(proc, timeout=10.0):
    """Ends `proc` by pid: SIGINT, then SIGKILL after `timeout`. Returns its output."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate(timeout=timeout)
    return out, err


@pytest.mark.parametrize("rate", [1.0, 2.0])
def test_replay_reaches_rclpy_with_the_recorded_timing(recording, domain, ros, rate,
                                                       tmp_path):
    # Deep reader queues: this test checks timing, not what a slow Python reader drops.
    qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE)
    points, density = [], []
    ros.node.create_subscription(
        PointCloud2, "/fountain/points", lambda m: points.append((time.monotonic(), m)), qos)
    ros.node.create_subscription(
        DensityDiagnostics, "/fountain/density",
        lambda m: density.append((time.monotonic(), m)), qos)
    # And deep writer queues: a busy machine slows the acknowledgements, and a keep-last
    # 2 writer would then replace samples the reader has not got yet.
    config = tmp_path / "node.toml"
    config.write_text("[ros2]\ndepth = 50\n")
    proc = start_replay(recording, domain, "--rate", str(rate), "--wait-for-subscribers",
                        "--topics", "/fountain/points,/fountain/density",
                        "--node-config", str(config))
    try:
        ros.spin_until(lambda: proc.poll() is not None, timeout=60, what="the replay to end")
        end = time.monotonic() + 10
        while time.monotonic() < end and (len(density) < STEPS or len(points) < STEPS):
            ros.spin_for(0.1)
        ros.spin_for(0.3)
    finally:
        out, err = stop(proc)
    assert proc.returncode == 0, err
    missing = sorted(set(range(STEPS)) - {m.step for _, m in density})
    assert len(density) == STEPS and len(points) == STEPS, (missing, len(points), err)
    assert f"replayed {2 * STEPS} messages of 2 topics" in err, err

    # Everything, once, in order, decoding to what was recorded.
    assert [m.step for _, m in density] == list(range(STEPS))
    want = recorded(recording, "/fountain/points")
    assert len(points) == len(want) == STEPS
    for (_, got), (_, data) in zip(points, want):
        # The recorded sample is CDR: 4-byte encapsulation, then the message; the cloud's
        # bytes are its last width * 32 bytes before the trailing is_dense byte.
        n = 32 * got.width
        assert got.point_step == 32 and got.width > 0
        assert bytes(got.data) == data[-1 - n:-1]

    # The timing: the whole replay lasts the recorded span over the rate, and the middle
    # frame comes half-way (not all at the end, not all at once).
    t = [a for a, _ in density]
    span = (STEPS - 1) * DT / rate
    measured = t[-1] - t[0]
    half = t[(STEPS - 1) // 2] - t[0]
    gap = statistics.median(b - a for a, b in zip(t, t[1:]))
    print(f"replay at rate {rate}: {measured:.3f} s for {span:.3f} s expected, middle frame "
          f"at {half:.3f} s, median gap {gap * 1e3:.1f} ms for {DT / rate * 1e3:.1f} ms")
    tolerance = 0.1 + 0.15 * span
    assert abs(measured - span) < tolerance, (measured, span)
    assert abs(half - (STEPS - 1) // 2 * DT / rate) < tolerance, (half, span)


def test_replay_stops_cleanly_on_sigint_while_looping(recording, domain):
    proc = start_replay(recording, domain, "--loop", "--rate", "0.5")
    try:
        time.sleep(2.5)
        assert proc.poll() is None, "still looping"
    finally:
        out, err = stop(proc)
    assert proc.returncode == 0, err
    assert "stopped" in err and "replayed" in err, err


def test_a_live_run_with_outside_inputs_resimulates_bit_for_bit(start_node, ros, tmp_path):
    rec = tmp_path / "live.mcap"
    node = start_node("--no-iox2", "--record", str(rec))
    density = ros.collect(DensityDiagnostics, "/fountain/density")
    pump = ros.node.create_publisher(PumpCommand, "/fountain/pump", 10)
    note = ros.node.create_publisher(Note, "/fountain/note", 10)
    ros.spin_until(lambda: density, what="density")
    ros.spin_until(
        lambda: pump.get_subscription_count() and note.get_subscription_count(),
        what="subscriptions",
    )
    pump.publish(PumpCommand(mode=PumpCommand.MODE_MANUAL, speed=3.25, jitter=0.5))
    ros.spin_until(lambda: density[-1].pump_speed == pytest.approx(3.25), what="manual")
    pump.publish(PumpCommand(mode=PumpCommand.MODE_MUSIC))
    note.publish(Note(pitch=70.5, loudness=0.8, duration=0.25))
    ros.spin_until(lambda: density[-1].pump_speed != pytest.approx(3.25), what="music")
    note.publish(Note(pitch=-1.0, loudness=0.0, duration=0.0))  # a rest
    ros.spin_for(0.5)
    assert node.stop(signal.SIGINT) == 0, node.output()

    info = fountain("info", str(rec))
    assert info.returncode == 0, info.stderr
    assert "state:     complete" in info.stdout, info.stdout
    inputs = [line for line in info.stdout.splitlines() if "/fountain/inputs" in line]
    assert inputs and int(inputs[0].split()[1]) == 4, info.stdout

    r = fountain("replay", "--resimulate", str(rec))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "identical:" in r.stdout and "4 inputs applied" in r.stdout, r.stdout


def test_replay_republishes_points_and_density_on_iceoryx2(recording, tmp_path):
    import sys
    import uuid

    sys.path.insert(0, str(Path(__file__).parent))
    import iox2_peer as peer

    prefix = f"fountain_replay_{os.getpid()}_{uuid.uuid4().hex[:8]}"
    config = tmp_path / "node.toml"
    config.write_text("[ros2]\nenabled = false\n")
    # Looping, so the reader, which subscribes late, still sees whole frames.
    proc = subprocess.Popen(
        [str(BIN), "replay", str(recording), "--loop", "--rate", "4", "--node-config",
         str(config), "--iox2-prefix", prefix],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        reader = peer.Reader(prefix)
        clouds = [data for _, data in recorded(recording, "/fountain/points")]
        frames = []
        for _ in range(12):
            frames.append(reader.next_frame())
        densities = reader.densities()
    finally:
        out, err = stop(proc)
    assert proc.returncode == 0, err
    for header, particles in frames:
        assert header.layout_version == 2  # iox2::LAYOUT_VERSION
        assert 0 <= header.step < STEPS
        n = header.particle_count
        assert n == len(particles) > 0
        # The particles are the recorded cloud of that step, bit for bit.
        want = clouds[header.step][-1 - 32 * n:-1]
        assert bytes(particles) == want, f"step {header.step}"
        assert header.sim_time_ns == round((header.step + 1) * DT * 1e9) or abs(
            header.sim_time_ns - (header.step + 1) * DT * 1e9) < 1e3
    assert densities and all(0 <= d.step < STEPS for d in densities)
