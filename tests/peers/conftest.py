"""Fixtures for the ROS 2 peer tests: the node binary, started per test on its own domain
and always stopped by pid with a timeout; an rclpy node on the same domain."""

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
# rclpy's Fast DDS advertises 127.0.0.1 only (read once, when the first participant starts).
os.environ.setdefault(
    "FASTDDS_DEFAULT_PROFILES_FILE", str(REPO / "tests" / "peers" / "fastdds_localhost.xml")
)
BIN = Path(os.environ.get("FOUNTAIN_BIN", REPO / "target" / "debug" / "fountain"))
SCENE = REPO / "config" / "small.toml"
# Each test gets its own domain (its own DDS ports), away from the ones people use.
DOMAIN_BASE = int(os.environ.get("FOUNTAIN_TEST_DOMAIN_BASE", "140"))
_next_domain = [DOMAIN_BASE]


def rtps_port_range(domain):
    """The UDP ports RTPS uses on `domain` (PB=7400, DG=250)."""
    base = 7400 + 250 * domain
    return base, base + 249


@pytest.fixture
def domain(monkeypatch):
    d = _next_domain[0]
    _next_domain[0] += 1
    monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return d


class NodeProcess:
    def __init__(self, args, domain, tmp_path):
        self.log_path = tmp_path / "node.log"
        self.log = open(self.log_path, "w")
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        # Its own iceoryx2 names too: a node on the default `fountain` prefix (another run
        # of these tests, a soak) would make this one fail to start.
        iox2 = []
        if "--no-iox2" not in args and "--iox2-prefix" not in args:
            iox2 = ["--iox2-prefix", f"fountain_peer_{os.getpid()}_{domain}"]
        self.proc = subprocess.Popen(
            [str(BIN), "run", "--scene", str(SCENE), *iox2, *args],
            stdout=self.log,
            stderr=subprocess.STDOUT,
            env=env,
            cwd=REPO,
        )

    def output(self):
        if not self.log.closed:
            self.log.flush()
        return self.log_path.read_text()

    def stop(self, sig=signal.SIGINT, timeout=10.0):
        """Signals the node and waits; kills it if it does not stop. Returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=timeout)
        self.log.close()
        return self.proc.returncode


@pytest.fixture
def start_node(domain, tmp_path):
    started = []

    def start(*args):
        n = NodeProcess(list(args), domain, tmp_path)
        started.append(n)
        return n

    yield start
    for n in started:
        if n.proc.poll() is None:
            n.proc.kill()
            n.proc.wait(timeout=10)
        if not n.log.closed:
            n.log.close()


@pytest.fixture
def ros(domain):
    import rclpy
    from rclpy.node import Node

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node(f"peer_{domain}", context=ctx)
    yield Peer(node, ctx)
    node.destroy_node()
    rclpy.shutdown(context=ctx)


class Peer:
    """An rclpy node with helpers that spin until a condition holds or a timeout."""

    def __init__(self, node, ctx):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.node = node
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(node)
        self.rclpy = rclpy

    def spin_until(self, cond, timeout=20.0, what="condition"):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)
            if cond():
                return
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def collect(self, msg_type, topic, qos=10):
        got = []
        self.node.create_subscription(msg_type, topic, got.append, qos)
        return got

    def call(self, srv_type, name, request, timeout=20.0):
        client = self.node.create_client(srv_type, name)
        self.spin_until(lambda: client.service_is_ready(), timeout, f"service {name}")
        future = client.call_async(request)
        self.spin_until(future.done, timeout, f"reply from {name}")
        return future.result()
