"""End to end: `fountain notes score` publishes a rising scale on /fountain/note over ROS 2,
the node (`fountain run`) plays it into the pump, and the jet, measured from the particles
on /fountain/points, rises higher note by note. Also measures the delay from a note's
publication to the pump's response on /fountain/density (steps and ms), and prints it.

Peers are real: rclpy (Fast DDS) subscribes to the node's topics, the Rust binaries run as
separate processes. Own ROS_DOMAIN_ID, loopback only; every process is stopped by pid with
a timeout, also when the test fails.

Run: `. target/peers-env.sh && pytest -s tests/peers/test_music_notes.py` (after
`cargo build`; tests/run.sh does both).
"""

import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from sensor_msgs.msg import PointCloud2
from fountain_msgs.msg import DensityDiagnostics, Note

REPO = Path(__file__).resolve().parents[2]
FOUNTAIN = Path(os.environ.get("FOUNTAIN_BIN", REPO / "target" / "debug" / "fountain"))

# A rising scale in minor thirds, C4 to C5: each step is 1.25 m/s of pump speed in the
# scene's mapping (C4 = 7 m/s ... C5 = 12 m/s), about 1 m of jet height or more, well
# above the spray of the scene's 0.5 m/s jitter. (A whole-tone scale, 0.83 m/s a step,
# was tried first: in a 1 × 1 m basin the water falling back into the jet made one step
# come out lower.)
SCALE = [60, 63, 66, 69, 72]
# Simulated seconds each note must sound: a 12 m/s jet reaches its top in v/g = 1.2 s,
# and then it is measured for a while.
NOTE_SIM_SECONDS = 3.0
# The part of each note (simulated s from the pump's response) the height is measured
# over: after the jet has had time to rise.
SETTLE_SECONDS = 1.5
# Notes are published in real time; on a slow machine the node runs behind real time, so
# the notes are spaced by the node's measured real-time factor, within these bounds (s).
NOTE_WALL_SECONDS = (3.0, 15.0)


def domain_id():
    # Own domain per run: the pid spreads concurrent runs (other tests use other ranges).
    return 150 + os.getpid() % 60


def scene_without_score(tmp: Path) -> Path:
    """config/musical_fountain.toml without its built-in melody (its [[music.notes]] come
    last): same pool, jet and pitch → speed mapping, and no music until a note arrives."""
    text = (REPO / "config" / "musical_fountain.toml").read_text()
    text = text[: text.index("[[music.notes]]")]
    p = tmp / "fountain_no_score.toml"
    p.write_text(text)
    return p


def score_file(tmp: Path, spacing: float) -> Path:
    # A rest first: the publisher waits for one subscriber (the node, or this probe) and
    # the other may match a moment later; the rest changes nothing (the scene's pump is
    # the idle speed already) and gives both time to match before the scale.
    p = tmp / "rising.toml"
    p.write_text(
        "[[notes]]\ntime = 0.0\npitch = -1\n\n"
        + "".join(
            f"[[notes]]\ntime = {(i + 1) * spacing}\npitch = {pitch}\n\n"
            for i, pitch in enumerate(SCALE)
        )
    )
    return p


class Processes:
    """Started processes, stopped by pid at the end (SIGINT, then SIGKILL after a timeout)."""

    def __init__(self, env):
        self.env = env
        self.procs = []

    def start(self, args, log: Path):
        f = open(log, "wb")
        p = subprocess.Popen(args, env=self.env, stdout=f, stderr=subprocess.STDOUT)
        self.procs.append((p, f, log))
        return p

    def stop_all(self):
        for p, f, _ in self.procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGINT)
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    os.kill(p.pid, signal.SIGKILL)
                    p.wait(timeout=10)
            f.close()

    def logs(self):
        return "\n".join(f"--- {log.name}\n{log.read_text(errors='replace')[-3000:]}" for _, _, log in self.procs)


@pytest.fixture
def env():
    e = dict(os.environ)
    e["ROS_DOMAIN_ID"] = str(domain_id())
    e["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    e.setdefault("RUST_LOG", "warn,rustdds=error,fountain=info")
    os.environ.update({k: e[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    return e


@pytest.fixture
def procs(env):
    p = Processes(env)
    yield p
    p.stop_all()


class Recorder:
    """What rclpy sees: per points cloud (receipt wall time, sim time, top of the jet), per
    density message (receipt wall time, step, pump speed), per note (receipt, stamp, pitch)."""

    def __init__(self):
        rclpy.init()
        self.node = rclpy.create_node("music_e2e_probe")
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        self.clouds, self.density, self.notes = [], [], []
        self.lock = threading.Lock()
        self.node.create_subscription(PointCloud2, "/fountain/points", self.on_points, qos)
        self.node.create_subscription(DensityDiagnostics, "/fountain/density", self.on_density, qos)
        self.node.create_subscription(Note, "/fountain/note", self.on_note, qos)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self.spin, daemon=True)
        self.thread.start()

    def spin(self):
        while self.running:
            self.executor.spin_once(timeout_sec=0.05)

    def on_points(self, m):
        names = [f.name for f in m.fields]
        z_off = m.fields[names.index("z")].offset
        raw = np.frombuffer(bytes(m.data), dtype=np.uint8).reshape(-1, m.point_step)
        z = raw[:, z_off : z_off + 4].copy().view("<f4").ravel()
        sim = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        with self.lock:
            self.clouds.append((time.time(), sim, float(z.max()) if z.size else float("nan")))

    def on_density(self, m):
        with self.lock:
            sim = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
            self.density.append((time.time(), m.step, m.pump_speed, sim))

    def on_note(self, m):
        with self.lock:
            self.notes.append((time.time(), m.stamp.sec + m.stamp.nanosec * 1e-9, m.pitch))

    def close(self):
        self.running = False
        self.thread.join(timeout=5)
        self.node.destroy_node()
        rclpy.shutdown()


def wait_for(what, cond, timeout, procs):
    end = time.time() + timeout
    while time.time() < end:
        if cond():
            return
        time.sleep(0.05)
    pytest.fail(f"timed out waiting for {what}\n{procs.logs()}")


def test_a_rising_scale_makes_the_jet_rise_note_by_note(tmp_path, env, procs):
    assert FOUNTAIN.exists(), f"{FOUNTAIN} not built (cargo build)"
    rec = Recorder()
    try:
        node = procs.start(
            # ROS 2 only: a node on the default iceoryx2 names elsewhere would stop this one.
            [str(FOUNTAIN), "run", "--no-iox2", "--scene", str(scene_without_score(tmp_path))],
            tmp_path / "node.log",
        )
        wait_for("the node's first clouds", lambda: len(rec.clouds) > 10, 60, procs)
        assert node.poll() is None, procs.logs()
        # The node's real-time factor over two wall seconds sets the notes' spacing.
        with rec.lock:
            w0, s0, _ = rec.clouds[-1]
        time.sleep(2.0)
        with rec.lock:
            w1, s1, _ = rec.clouds[-1]
        rtf = (s1 - s0) / (w1 - w0)
        spacing = min(max(NOTE_SIM_SECONDS / max(rtf, 1e-3), NOTE_WALL_SECONDS[0]), NOTE_WALL_SECONDS[1])
        print(f"\nnode real-time factor {rtf:.2f}: notes every {spacing:.1f} s")
        notes = procs.start(
            [str(FOUNTAIN), "notes", "score", str(score_file(tmp_path, spacing))],
            tmp_path / "notes.log",
        )
        limit = 30 + (len(SCALE) + 1) * spacing
        try:
            rc = notes.wait(timeout=limit)
        except subprocess.TimeoutExpired:
            pytest.fail(f"fountain notes still running after {limit} s\n{procs.logs()}")
        assert rc == 0, procs.logs()
        # Let the last note's jet rise and be seen.
        time.sleep(spacing)
        assert node.poll() is None, f"the node stopped\n{procs.logs()}"
    finally:
        rec.close()

    with rec.lock:
        clouds, density, got = list(rec.clouds), list(rec.density), list(rec.notes)
    got = [n for n in got if n[2] >= 0]
    assert [p for _, _, p in got] == SCALE, f"notes seen on /fountain/note: {got}\n{procs.logs()}"

    # Each note's delay: from its publication (its stamp, wall time) to the first density
    # message, received after it, whose pump speed moved; steps counted from the last
    # message received before the publication.
    responses, delays = [], []
    for (_, t0, pitch) in got:
        before = [d for d in density if d[0] < t0]
        after = [d for d in density if d[0] >= t0]
        assert before and after, f"no density messages around the note {pitch}"
        held = before[-1][2]
        moved = next((d for d in after if abs(d[2] - held) > 1e-6), None)
        assert moved is not None, f"the pump never answered note {pitch}"
        responses.append(moved[3])
        delays.append((moved[1] - before[-1][1], (moved[0] - t0) * 1e3))
    # Each note's jet, in simulated time: from the pump's response plus the time to rise,
    # to the next note's response.
    ends = responses[1:] + [max(c[1] for c in clouds)]
    heights = []
    for (t0, t1, pitch) in zip(responses, ends, SCALE):
        tops = [top for (_, sim, top) in clouds if t0 + SETTLE_SECONDS <= sim < t1]
        assert len(tops) >= 5, f"only {len(tops)} clouds for pitch {pitch} ({t0:.2f}..{t1:.2f} s)\n{procs.logs()}"
        heights.append(float(np.median(tops)))

    print("\npitch | jet top (median of per-cloud max z), m")
    for pitch, h in zip(SCALE, heights):
        print(f"{pitch:>5} | {h:6.2f}")
    print("note → pump response: steps, ms (publish stamp to rclpy receipt of the changed density)")
    for pitch, (steps, ms) in zip(SCALE, delays):
        print(f"{pitch:>5} | {steps:>3} steps | {ms:7.1f} ms")
    print("pitch → jet top rise: " + ", ".join(f"{h:.2f}" for h in heights))
    ms = [d[1] for d in delays]
    print(f"delay: median {np.median(ms):.1f} ms, max {max(ms):.1f} ms; "
          f"steps median {np.median([d[0] for d in delays]):.0f}, max {max(d[0] for d in delays)}")

    for (p0, h0), (p1, h1) in zip(zip(SCALE, heights), zip(SCALE[1:], heights[1:])):
        assert h1 > h0, f"the jet did not rise from pitch {p0} ({h0:.2f} m) to {p1} ({h1:.2f} m): {heights}"
