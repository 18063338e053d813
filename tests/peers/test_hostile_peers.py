"""Dying and demanding ROS 2 peers against `fountain run` (issue 17, cases 6 and 7): a
`/fountain/points` subscriber killed with SIGKILL costs the node no memory while its lease
runs out; service replies larger than one datagram (fragmented) reach rclpy and leave the
client usable; a parameter flood is answered."""

import select
import signal
import subprocess
import sys
import time
from pathlib import Path

from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters

HERE = Path(__file__).resolve().parent


def rss_mb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise AssertionError(f"no VmRSS for pid {pid}")


def read_line(proc, timeout):
    """One line of `proc`'s stdout within `timeout` s, else None."""
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    return proc.stdout.readline() if ready else None


def test_a_killed_points_reader_costs_the_node_no_memory(start_node):
    node = start_node()
    reader = subprocess.Popen(
        [sys.executable, str(HERE / "points_reader.py"), "--clouds", "10"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = read_line(reader, 30.0)
        assert line and line.startswith("ready"), f"the reader got no clouds: {line!r}"
        time.sleep(2.0)
        before = rss_mb(node.proc.pid)
        reader.send_signal(signal.SIGKILL)
        reader.wait(timeout=10)
        # Fast DDS's default lease is 20 s: for all of this window the node still
        # counts the dead reader as matched, and it never acknowledges anything.
        samples = []
        for _ in range(15):
            time.sleep(1.0)
            samples.append(rss_mb(node.proc.pid))
        growth = max(samples) - before
        print(f"node RSS {before:.0f} MB before the kill, {samples} MB after")
        # Upstream RustDDS kept every cloud for the dead reader: +36 MB in 15 s.
        assert growth < 8.0, f"RSS grew {growth:.1f} MB after the reader died: {samples}"
        assert node.proc.poll() is None, node.output()[-3000:]
    finally:
        if reader.poll() is None:
            reader.kill()
            reader.wait(timeout=10)
    assert node.stop() == 0, node.output()[-3000:]
    assert "panicked" not in node.output()


class Client:
    """One rclpy client, used for every call (a lost reply used to block the next)."""

    def __init__(self, ros, srv_type, name):
        self.ros = ros
        self.client = ros.node.create_client(srv_type, name)
        ros.spin_until(self.client.service_is_ready, 20.0, f"service {name}")

    def call(self, request, timeout=10.0):
        future = self.client.call_async(request)
        self.ros.spin_until(future.done, timeout, "a reply")
        return future.result()


def test_large_service_replies_reach_rclpy_and_the_client_goes_on(start_node, ros):
    node = start_node()
    get = Client(ros, GetParameters, "/fountain/get_parameters")
    describe = Client(ros, DescribeParameters, "/fountain/describe_parameters")
    names = ["pump_speed", "solver_iterations", "points_rate_hz", "use_sim_time"]

    r = get.call(GetParameters.Request(names=names[:1]))
    assert len(r.values) == 1 and r.values[0].double_value == 5.0
    # 40 values: about 2.2 KB of reply, more than one datagram of 1452 bytes.
    r = get.call(GetParameters.Request(names=names * 10))
    assert len(r.values) == 40
    assert [v.double_value for v in r.values[::4]] == [5.0] * 10
    r = describe.call(DescribeParameters.Request(names=(names * 8)[:30]))
    assert len(r.descriptors) == 30
    assert [d.name for d in r.descriptors[:4]] == names
    long_name = "p" * 2000
    r = get.call(GetParameters.Request(names=[long_name]))
    assert len(r.values) == 1 and r.values[0].type == 0, "not set"
    r = describe.call(DescribeParameters.Request(names=[long_name]))
    assert len(r.descriptors) <= 1
    # The same clients answer a small call afterwards.
    r = get.call(GetParameters.Request(names=names[:1]))
    assert len(r.values) == 1 and r.values[0].double_value == 5.0
    assert len(describe.call(DescribeParameters.Request(names=names[:1])).descriptors) == 1
    lst = Client(ros, ListParameters, "/fountain/list_parameters")
    assert set(names) <= set(lst.call(ListParameters.Request()).result.names)
    assert node.stop() == 0
    assert "panicked" not in node.output(), node.output()[-3000:]


def test_a_parameter_flood_is_answered(start_node, ros):
    """1,000 calls, ten in flight at a time (a ROS 2 client's default request history is
    keep-last 10), every fifth one with a 40-value (fragmented) reply."""
    node = start_node()
    get = Client(ros, GetParameters, "/fountain/get_parameters")
    names = ["pump_speed", "solver_iterations", "points_rate_hz", "use_sim_time"]
    total, in_flight, answered, sent = 1000, [], 0, 0
    deadline = time.monotonic() + 120.0
    while (sent < total or in_flight) and time.monotonic() < deadline:
        while sent < total and len(in_flight) < 10:
            k = 40 if sent % 5 == 0 else 1
            req = GetParameters.Request(names=(names * 10)[:k])
            in_flight.append((k, get.client.call_async(req), time.monotonic()))
            sent += 1
        ros.executor.spin_once(timeout_sec=0.05)
        still = []
        for k, f, t in in_flight:
            if f.done():
                assert len(f.result().values) == k
                answered += 1
            elif time.monotonic() - t > 10.0:
                raise AssertionError(f"a call unanswered for 10 s ({answered} answered)")
            else:
                still.append((k, f, t))
        in_flight = still
    print(f"{answered} of {total} calls answered")
    assert answered == total
    assert node.stop() == 0
    assert "panicked" not in node.output(), node.output()[-3000:]


def test_a_pipelined_parameter_flood_is_answered(start_node, ros):
    """1,000 calls sent at once by a client with the parameter services' QoS of rclcpp
    (`rclcpp::ParametersQoS`: keep-last 1000, as rclcpp's AsyncParametersClient uses), so
    the client keeps every request and reply. ros2-client's parameter services kept only
    the last request (keep-last 1): 875 of 1,000 were answered."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    node = start_node()
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    client = ros.node.create_client(GetParameters, "/fountain/get_parameters", qos_profile=qos)
    ros.spin_until(client.service_is_ready, 20.0, "service /fountain/get_parameters")
    futures = [client.call_async(GetParameters.Request(names=["pump_speed"])) for _ in range(1000)]
    end = time.monotonic() + 30.0
    while time.monotonic() < end and not all(f.done() for f in futures):
        ros.executor.spin_once(timeout_sec=0.05)
    answered = sum(f.done() for f in futures)
    print(f"{answered} of 1000 pipelined calls answered")
    assert answered == 1000
    assert all(len(f.result().values) == 1 for f in futures)
    assert node.stop() == 0


def loop_values(diags):
    """The key/values of the newest `fountain: loop` status on /diagnostics."""
    for array in reversed(diags):
        for status in array.status:
            if status.name == "fountain: loop":
                return {kv.key: kv.value for kv in status.values}
    return {}


def input_counts(values, source):
    """(accepted, rejected, dropped) of `source` in a `fountain: loop` status."""
    accepted = int(values.get(f"accepted {source}", 0))
    rejected = sum(int(v) for k, v in values.items() if k.startswith(f"rejected {source}: "))
    dropped = sum(int(v) for k, v in values.items() if k.startswith(f"dropped {source}: "))
    return accepted, rejected, dropped


def test_a_dds_flood_is_accounted_for(start_node, ros):
    """Issue 17: the node's keep-last 10 pump and note subscriptions overwrite what it has
    not read when a writer outruns it, and DDS says nothing of it. The node now counts
    each writer's sequence-number gaps: accepted + rejected + dropped on /diagnostics is
    what rclpy sent, exactly (from the first sample the node took from the writer)."""
    import math

    from diagnostic_msgs.msg import DiagnosticArray
    from fountain_msgs.msg import Note, PumpCommand

    node = start_node("--as-fast-as-possible")
    diags = ros.collect(DiagnosticArray, "/diagnostics")
    pump = ros.node.create_publisher(PumpCommand, "/fountain/pump", 10)
    note = ros.node.create_publisher(Note, "/fountain/note", 10)
    ros.spin_until(
        lambda: pump.get_subscription_count() and note.get_subscription_count(),
        what="the node's subscriptions",
    )
    # The first sample the node takes from a writer sets where it counts from (a volatile
    # subscription never sees what was sent before it matched).
    pump.publish(PumpCommand(mode=PumpCommand.MODE_MANUAL, speed=math.nan))
    note.publish(Note(pitch=300.0, loudness=1.0))
    sources = ["/fountain/pump", "/fountain/note"]
    ros.spin_until(
        lambda: all(sum(input_counts(loop_values(diags), s)) == 1 for s in sources),
        timeout=30.0,
        what="the first samples counted",
    )
    sent = {s: 1 for s in sources}
    for i in range(5000):
        bad = i % 2 == 1
        if i % 50 == 25:
            # A truncated PumpCommand (CDR_LE header, `mode`, one byte of `speed`): it
            # keeps its sequence number, so it counts as rejected, not also as lost.
            pump.publish(b"\x00\x01\x00\x00\x01\x00\x00\x00\x00")
        else:
            pump.publish(
                PumpCommand(
                    mode=PumpCommand.MODE_MANUAL, speed=math.nan if bad else 1.0 + i * 1e-4
                )
            )
        note.publish(Note(pitch=300.0 if bad else 60.0, loudness=1.0))
        sent["/fountain/pump"] += 1
        sent["/fountain/note"] += 1
    # Reliable: every sample is taken by the node or skipped, in the end.
    try:
        ros.spin_until(
            lambda: all(sum(input_counts(loop_values(diags), s)) == sent[s] for s in sources),
            timeout=60.0,
            what="every sample sent accounted for",
        )
    finally:
        values = loop_values(diags)
        for s in sources:
            a, r, d = input_counts(values, s)
            print(f"DDS flood {s}: {sent[s]} sent, {a} accepted, {r} rejected, {d} dropped")
    for s in sources:
        a, r, d = input_counts(values, s)
        assert d > 0, f"{s}: the flood outran the node, but no loss was counted: {values}"
        assert a > 0 and r > 0, values
        assert a + r + d == sent[s], values
    assert int(values["dropped_inputs"]) == sum(input_counts(values, s)[2] for s in sources)
    # Of the 100 truncated samples, the node took some (about one in five is taken).
    assert int(values.get("rejected /fountain/pump: malformed", 0)) > 0, values
    assert node.proc.poll() is None, node.output()[-3000:]
    assert node.stop() == 0, node.output()[-3000:]
    out = node.output()
    assert "panicked" not in out
    assert "on /fountain/pump lost before the node read them (sequence gap" in out, out[-3000:]
