"""`fountain run` against real rclpy (Fast DDS): outputs, services, commands, bad inputs,
SIGINT, and DDS on 127.0.0.1 only."""

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from fountain_msgs.msg import DensityDiagnostics, Note, PumpCommand
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2, PointField
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from conftest import rtps_port_range

FIELDS = ["x", "y", "z", "density", "vx", "vy", "vz", "rgb"]


def test_outputs_reach_rclpy(start_node, ros):
    node = start_node()
    points = ros.collect(PointCloud2, "/fountain/points")
    density = ros.collect(DensityDiagnostics, "/fountain/density")
    diags = ros.collect(DiagnosticArray, "/diagnostics")
    markers = ros.collect(MarkerArray, "/fountain/markers")
    clock = ros.collect(Clock, "/clock")
    ros.spin_until(
        lambda: points and density and diags and markers and len(clock) > 1,
        what="points, density, diagnostics, markers and clock",
    )
    cloud = points[-1]
    assert [f.name for f in cloud.fields] == FIELDS
    assert all(f.datatype == PointField.FLOAT32 and f.count == 1 for f in cloud.fields)
    assert [f.offset for f in cloud.fields] == list(range(0, 32, 4))
    assert cloud.height == 1
    assert cloud.width == density[-1].particle_count > 0
    assert cloud.point_step == 32 and cloud.row_step == 32 * cloud.width
    assert len(cloud.data) == 32 * cloud.width and not cloud.is_bigendian
    assert cloud.is_dense
    assert cloud.header.frame_id == "map"
    status = {s.name: s for s in diags[-1].status}
    assert "fountain: solver" in status
    keys = {kv.key for kv in status["fountain: solver"].values}
    assert {"mean_error_pct", "particles", "step"} <= keys
    assert status["fountain: solver"].level in (b"\x00", b"\x01", b"\x02", 0, 1, 2)
    types = sorted(m.type for m in markers[-1].markers)
    assert types == [3, 5], "a cylinder (faucet) and a line list (box)"
    # /clock is simulation time, and advances.
    t = [c.clock.sec + 1e-9 * c.clock.nanosec for c in clock]
    assert t[-1] > t[0] >= 0
    assert node.stop() == 0


def last_step(density):
    return density[-1].step if density else None


def test_pause_step_resume_reset(start_node, ros):
    start_node("--paused")
    density = ros.collect(DensityDiagnostics, "/fountain/density")
    ros.spin_for(1.0)
    assert density == [], "paused from the start: no step"
    r = ros.call(Trigger, "/fountain/step", Trigger.Request())
    assert r.success, r.message
    ros.spin_until(lambda: len(density) == 1, what="one step")
    assert density[0].step == 0
    ros.call(Trigger, "/fountain/step", Trigger.Request())
    ros.spin_until(lambda: len(density) == 2, what="a second step")
    assert density[1].step == 1
    ros.spin_for(0.5)
    assert len(density) == 2, "still paused"

    assert ros.call(Trigger, "/fountain/resume", Trigger.Request()).success
    ros.spin_until(lambda: last_step(density) >= 10, what="steps after resume")
    assert ros.call(Trigger, "/fountain/pause", Trigger.Request()).success
    ros.spin_for(0.5)
    held = last_step(density)
    ros.spin_for(1.0)
    assert last_step(density) == held, "no step while paused"
    # Step while running is refused and says why.
    assert ros.call(Trigger, "/fountain/resume", Trigger.Request()).success
    r = ros.call(Trigger, "/fountain/step", Trigger.Request())
    assert not r.success and "not paused" in r.message

    ros.spin_until(lambda: last_step(density) > held + 3, what="running again")
    assert ros.call(Trigger, "/fountain/reset", Trigger.Request()).success
    n = len(density)
    ros.spin_until(
        lambda: any(d.step < 3 for d in density[n:]), what="step count back near 0"
    )


def test_pump_and_note_change_pump_speed(start_node, ros):
    start_node()
    density = ros.collect(DensityDiagnostics, "/fountain/density")
    pump = ros.node.create_publisher(PumpCommand, "/fountain/pump", 10)
    note = ros.node.create_publisher(Note, "/fountain/note", 10)
    ros.spin_until(lambda: density, what="density")
    base = density[-1].pump_speed
    assert base == pytest.approx(5.0)  # small.toml's speed
    ros.spin_until(lambda: pump.get_subscription_count() > 0, what="pump subscription")

    ros.node.get_logger().info("manual 2.5")
    pump.publish(PumpCommand(mode=PumpCommand.MODE_MANUAL, speed=2.5, jitter=0.0))
    ros.spin_until(lambda: density[-1].pump_speed == pytest.approx(2.5), what="manual speed")

    # Back to music; a note two octaves... one octave above middle C: a faster jet.
    pump.publish(PumpCommand(mode=PumpCommand.MODE_MUSIC))
    ros.spin_until(lambda: note.get_subscription_count() > 0, what="note subscription")
    ros.spin_for(0.3)
    note.publish(Note(pitch=72.0, loudness=1.0, duration=0.0))
    ros.spin_until(lambda: density[-1].pump_speed > base * 1.2, what="a faster pump")
    high = density[-1].pump_speed
    note.publish(Note(pitch=48.0, loudness=1.0, duration=0.0))
    ros.spin_until(lambda: density[-1].pump_speed < base, what="a slower pump")
    assert density[-1].pump_speed < high
    assert density[-1].rejected_inputs == 0


def test_bad_inputs_are_rejected_counted_and_the_node_goes_on(start_node, ros):
    node = start_node()
    density = ros.collect(DensityDiagnostics, "/fountain/density")
    pump = ros.node.create_publisher(PumpCommand, "/fountain/pump", 10)
    note = ros.node.create_publisher(Note, "/fountain/note", 10)
    ros.spin_until(lambda: density, what="density")
    ros.spin_until(
        lambda: pump.get_subscription_count() and note.get_subscription_count(),
        what="subscriptions",
    )
    ros.spin_for(0.3)
    pump.publish(PumpCommand(mode=PumpCommand.MODE_MANUAL, speed=math.nan, jitter=0.0))
    note.publish(Note(pitch=200.0, loudness=1.0, duration=0.0))
    # CDR_LE header, then `mode` and one byte of `speed`: a truncated PumpCommand.
    pump.publish(b"\x00\x01\x00\x00\x01\x00\x00\x00\x00")
    ros.spin_until(lambda: density[-1].rejected_inputs == 3, what="three rejections")
    assert density[-1].pump_speed == pytest.approx(5.0), "state never saw them"
    step = density[-1].step
    ros.spin_until(lambda: density[-1].step > step + 5, what="the node keeps stepping")
    assert node.stop() == 0
    out = node.output()
    assert "speed" in out and "pitch" in out and "malformed" in out, out[-3000:]


def test_sigint_and_sigterm_stop_cleanly(start_node, ros):
    for sig in (signal.SIGINT, signal.SIGTERM):
        node = start_node()
        density = ros.collect(DensityDiagnostics, "/fountain/density")
        ros.spin_until(lambda: density, what="the node running")
        assert node.stop(sig) == 0, node.output()[-2000:]
        assert "stopped after" in node.output()


def test_steps_limit_exits_zero(start_node):
    node = start_node("--steps", "5", "--as-fast-as-possible")
    assert node.proc.wait(timeout=60) == 0
    assert "stopped after 5 steps" in node.output()


def test_parameters_are_validated(start_node, ros):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    start_node()
    density = ros.collect(DensityDiagnostics, "/fountain/density")
    ros.spin_until(lambda: density, what="density")

    def set_param(name, value):
        req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        return ros.call(SetParameters, "/fountain/set_parameters", req).results[0]

    assert set_param("pump_speed", 3.5).successful
    ros.spin_until(lambda: density[-1].pump_speed == pytest.approx(3.5), what="pump speed")
    assert set_param("solver_iterations", 2).successful
    ros.spin_until(lambda: density[-1].solver_iterations == 2, what="iterations")
    bad = set_param("solver_iterations", 0)
    assert not bad.successful and bad.reason
    assert not set_param("pump_speed", -1.0).successful
    ros.spin_for(0.3)
    assert density[-1].solver_iterations == 2
    assert density[-1].pump_speed == pytest.approx(3.5)


PLAIN_PEER = Path(__file__).with_name("plain_peer.py")


def udp_sockets(pid):
    """(address, port) of every UDP socket process `pid` holds, read from /proc."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[len("socket:[") : -1])
    found = []
    for table in ("udp", "udp6"):
        with open(f"/proc/{pid}/net/{table}") as f:
            next(f)
            for line in f:
                cols = line.split()
                if cols[9] not in inodes:
                    continue
                addr, port = cols[1].split(":")
                if table == "udp":
                    # The kernel prints the address as a native-endian 32-bit integer.
                    addr = socket.inet_ntoa(int(addr, 16).to_bytes(4, sys.byteorder))
                else:
                    addr = "udp6:" + addr
                found.append((addr, int(port, 16)))
    return found


def endpoint(field):
    """'127.0.0.1.7410' or '127.0.0.1.7410:' (tcpdump -n) -> ('127.0.0.1', 7410)."""
    addr, port = field.rstrip(":").rsplit(".", 1)
    return addr, int(port)


def test_dds_stays_on_127_0_0_1(start_node, domain, tmp_path):
    # The node against an rclpy peer as users run it: LOCALHOST, no Fast DDS profile, so
    # the peer advertises this host's LAN address and not 127.0.0.1. The node's sockets are
    # bound to 127.0.0.1 (its multicast listeners to the group address), so nothing from
    # another interface reaches it; every datagram of the domain goes 127.0.0.1 to
    # 127.0.0.1 over lo, both ways (the node reaches the peer's LAN locators on 127.0.0.1);
    # and the peer's pump command still arrives.
    assert shutil.which("tcpdump"), "tests/run.sh installs tcpdump"
    lo, hi = rtps_port_range(domain)
    flt = f"udp and (portrange {lo}-{hi} or udp[8:4] = 0x52545053)"
    pcap = tmp_path / "dds.pcap"
    dump = subprocess.Popen(
        ["tcpdump", "-i", "any", "-n", "-U", "-w", str(pcap), flt],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        time.sleep(1.0)
        assert dump.poll() is None, dump.stderr.read().decode()
        node = start_node()
        end = time.monotonic() + 20
        while "ROS 2 node /fountain on domain" not in node.output():
            assert time.monotonic() < end and node.proc.poll() is None, node.output()
            time.sleep(0.1)
        sockets = udp_sockets(node.proc.pid)
        env = {k: v for k, v in os.environ.items() if k != "FASTDDS_DEFAULT_PROFILES_FILE"}
        peer = subprocess.run(
            [sys.executable, str(PLAIN_PEER), "--speed", "2.5", "--seconds", "30"],
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert peer.returncode == 0, peer.stderr
        seen = json.loads(peer.stdout.strip().splitlines()[-1])
        assert node.stop() == 0
    finally:
        dump.send_signal(signal.SIGINT)
        try:
            dump.wait(timeout=10)
        except subprocess.TimeoutExpired:
            dump.kill()
            dump.wait(timeout=10)
    assert len(sockets) >= 3, sockets
    assert {a for a, _ in sockets} <= {"127.0.0.1", "239.255.0.1"}, sockets
    assert seen["density"] >= 20 and seen["pump_seen"], seen
    lines = subprocess.run(
        ["tcpdump", "-r", str(pcap), "-n"], capture_output=True, text=True
    ).stdout.splitlines()
    assert len(lines) > 30, "the capture saw the test's traffic"
    node_ports = {p for _, p in sockets}
    ours = 0
    for line in lines:
        f = line.split()
        assert f[1] == "lo", "an RTPS datagram off loopback:\n" + line
        src, dst = endpoint(f[4]), endpoint(f[6])
        if src[1] in node_ports or dst[1] in node_ports:
            ours += 1
            assert src[0] == dst[0] == "127.0.0.1", "the node used another address:\n" + line
    assert ours > 30, f"{ours} datagrams to or from the node"


def test_wire_bytes_are_what_rclpy_would_write(start_node, ros):
    # The node's samples, raw, equal rclpy's own serialisation of the same values: the
    # CDR the Rust mirrors produce (and MCAP will record) is rosidl's. RustDDS pads a
    # sample that fits one datagram with up to 3 zero bytes; rclpy's serialize_message
    # (and fountain::msgs::encode) does not.
    from rclpy.serialization import deserialize_message, serialize_message

    start_node()
    raw = {}
    for t, topic in [
        (DensityDiagnostics, "/fountain/density"),
        (DiagnosticArray, "/diagnostics"),
        (MarkerArray, "/fountain/markers"),
        (PointCloud2, "/fountain/points"),
        (Clock, "/clock"),
    ]:
        got = []
        ros.node.create_subscription(t, topic, got.append, 10, raw=True)
        raw[t] = got
    ros.spin_until(lambda: all(raw.values()), what="a raw sample of every output")
    for t, samples in raw.items():
        b = samples[-1]
        assert b[:4] == b"\x00\x01\x00\x00", t
        theirs = serialize_message(deserialize_message(b, t))
        # Same layout (the length, alignment included) and the same values; padding bytes
        # are not compared: Fast CDR leaves them uninitialised.
        assert 0 <= len(b) - len(theirs) < 4, (t.__name__, len(b), len(theirs))
        assert deserialize_message(theirs, t) == deserialize_message(b, t), t.__name__
