"""The fountain node's iceoryx2 services seen from Python processes (run by tests/run.sh
after `cargo build`): frames match `fountain simulate`, inputs go through the node's
validation, a reader killed mid-read hurts nobody, nodes with different prefixes never
mix. Every test uses its own service prefix; every process is stopped by pid."""

import json
import math
import os
import signal
import struct
import subprocess
import sys
import time
import uuid
from pathlib import Path

import iceoryx2 as iox2
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import iox2_peer as peer  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
FOUNTAIN = ROOT / "target" / "debug" / "fountain"
SCENE = ROOT / "config" / "small.toml"
PEER = Path(__file__).parent / "iox2_peer.py"
DT_NS = round(0.016666667 * 1e9)


def stop(proc, timeout=10.0):
    """Stops a process by pid: SIGTERM, then SIGKILL after `timeout`."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout)


@pytest.fixture
def procs():
    """Processes started by a test; all stopped afterwards, even when it fails."""
    started = []
    yield started
    for p in reversed(started):
        stop(p)


@pytest.fixture
def node_config(tmp_path):
    """ROS 2 off: these tests are about shared memory only."""
    path = tmp_path / "node.toml"
    path.write_text("[ros2]\nenabled = false\n")
    return path


def prefix():
    return f"fountain_test_{os.getpid()}_{uuid.uuid4().hex[:8]}"


def start_node(procs, node_config, prefix, *extra, scene=SCENE, fast=False):
    args = [
        str(FOUNTAIN),
        "run",
        "--scene",
        str(scene),
        "--node-config",
        str(node_config),
        "--iox2-prefix",
        prefix,
    ]
    if fast:
        args.append("--as-fast-as-possible")
    p = subprocess.Popen(args + list(extra), stdout=subprocess.DEVNULL)
    procs.append(p)
    return p


def start_reader(procs, prefix, frames, *extra):
    p = subprocess.Popen(
        [sys.executable, str(PEER), "read", prefix, str(frames), *extra],
        stdout=subprocess.PIPE,
        text=True,
    )
    procs.append(p)
    return p


def simulate_positions(tmp_path, steps):
    out = tmp_path / f"sim_{steps}.bin"
    subprocess.run(
        [
            str(FOUNTAIN),
            "simulate",
            "--scene",
            str(SCENE),
            "--steps",
            str(steps),
            "-q",
            "--positions",
            str(out),
        ],
        check=True,
        timeout=120,
    )
    data = out.read_bytes()
    return list(struct.iter_unpack("<3f", data))


def wait_density(reader, predicate, timeout=20.0):
    """The first Density for which `predicate` holds; fails after `timeout`."""
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        reader.next_sample(timeout=max(0.1, deadline - time.monotonic()))
        for d in reader.densities():
            last = d
            if predicate(d):
                return d
    raise AssertionError(
        f"no density matched; last: pump {last and last.pump_speed}, "
        f"rejected {last and last.rejected_inputs}"
    )


def test_frames_match_simulate(procs, node_config, tmp_path):
    p = prefix()
    node = start_node(procs, node_config, p)
    reader = peer.Reader(p)
    header, particles = reader.next_frame()
    assert header.layout_version == peer.LAYOUT_VERSION == 2
    last = header.step
    for _ in range(10):
        h, particles = reader.next_frame()
        assert h.step > last, "steps go forward"
        assert h.particle_count == header.particle_count == len(particles)
        assert h.sim_time_ns == pytest.approx((h.step + 1) * DT_NS, abs=h.step + 2)
        last, header = h.step, h
    assert node.poll() is None
    # `step` is the index of the step taken: the world has taken step + 1 steps.
    expected = simulate_positions(tmp_path, header.step + 1)
    assert len(expected) == header.particle_count
    got = [(q.x, q.y, q.z) for q in particles]
    # Bit-identical: same scene, seed and no inputs, same frame.
    assert [struct.pack("<3f", *e) for e in expected] == [
        struct.pack("<3f", *g) for g in got
    ]


def test_eight_readers_at_once(procs, node_config):
    p = prefix()
    start_node(procs, node_config, p)
    readers = [start_reader(procs, p, 5) for _ in range(8)]
    for r in readers:
        out, _ = r.communicate(timeout=60)
        assert r.returncode == 0
        lines = [json.loads(x) for x in out.splitlines()]
        assert len(lines) == 5
        steps = [x["step"] for x in lines]
        assert steps == sorted(set(steps))
        assert all(x["count"] == lines[0]["count"] > 0 for x in lines)
        assert all(math.isfinite(x["max_z"]) for x in lines)


def test_inputs_over_shared_memory_are_validated(procs, node_config):
    p = prefix()
    start_node(procs, node_config, p)
    reader = peer.Reader(p)
    writer = peer.Writer(p)
    # Manual pump: the diagnostics follow.
    writer.send_pump(1, 2.5)
    d = wait_density(reader, lambda d: d.pump_speed == pytest.approx(2.5))
    rejected = d.rejected_inputs
    # Invalid commands and notes: refused, counted, state unchanged.
    writer.send_pump(1, float("nan"))
    writer.send_pump(7, 1.0)
    writer.send_note(200.0)
    d = wait_density(reader, lambda d: d.rejected_inputs >= rejected + 3)
    assert d.rejected_inputs == rejected + 3
    assert d.pump_speed == pytest.approx(2.5)
    # Back to music: C5 maps to 4 + (72 − 48)/(84 − 48)·(14 − 4) m/s with the default
    # [music] mapping (the slew limit ramps the pump there in a few steps).
    writer.send_pump(0, 0.0)
    writer.send_note(72.0, loudness=1.0)
    expected = 4.0 + (72.0 - 48.0) / (84.0 - 48.0) * (14.0 - 4.0)
    d = wait_density(reader, lambda d: d.pump_speed == pytest.approx(expected, rel=1e-5))
    assert d.rejected_inputs == rejected + 3


def test_reader_killed_while_holding_a_sample(procs, node_config):
    p = prefix()
    node = start_node(procs, node_config, p)
    holder = start_reader(procs, p, 1, "--hold", "60")
    first = json.loads(holder.stdout.readline())
    assert holder.stdout.readline().startswith("HOLDING")
    holder.send_signal(signal.SIGKILL)
    holder.wait(10)
    # The node goes on and cleans up the dead reader's node.
    time.sleep(2.0)
    assert node.poll() is None
    reader = peer.Reader(p)
    steps = [reader.next_frame()[0].step for _ in range(5)]
    assert steps[0] > first["step"] and steps == sorted(set(steps))
    dead = [
        s._0.id.pid()
        for s in iox2.Node.list(iox2.ServiceType.Ipc, iox2.config.global_config())
        if isinstance(s, iox2.NodeState.Dead)
    ]
    assert holder.pid not in dead, "the node removed the killed reader's resources"


def test_two_nodes_do_not_mix_and_restart_after_a_crash(procs, node_config):
    p1, p2 = prefix(), prefix()
    n1 = start_node(procs, node_config, p1)
    start_node(procs, node_config, p2)
    r1, r2 = peer.Reader(p1), peer.Reader(p2)
    w1 = peer.Writer(p1)
    w1.send_pump(1, 1.25)
    wait_density(r1, lambda d: d.pump_speed == pytest.approx(1.25))
    for _ in range(5):
        h, _ = r2.next_frame()
        assert h.pump_speed == pytest.approx(5.0), "node 2 never saw node 1's command"
    for d in r2.densities():
        assert d.pump_speed == pytest.approx(5.0)
    # Crash node 1 and start it again on the same names.
    n1.send_signal(signal.SIGKILL)
    n1.wait(10)
    del r1, w1
    n1 = start_node(procs, node_config, p1)
    r1 = peer.Reader(p1)
    h, _ = r1.next_frame(timeout=30)
    assert n1.poll() is None
    assert h.pump_speed == pytest.approx(5.0), "a fresh node, at the scene's speed"


def test_fountain_notes_over_iox2_drive_the_pump(procs, node_config, tmp_path):
    """`fountain notes score --transport iox2` publishes on the node's `<prefix>/note`;
    the pump in the node's diagnostics follows the notes in order."""
    p = prefix()
    start_node(procs, node_config, p)
    reader = peer.Reader(p)
    reader.next_frame()  # the node is up and subscribed
    pitches = [60, 66, 72]
    score = tmp_path / "scale.toml"
    score.write_text(
        "".join(f"[[notes]]\ntime = {i * 2.0}\npitch = {q}\n\n" for i, q in enumerate(pitches))
    )
    notes = subprocess.Popen(
        [
            str(FOUNTAIN),
            "notes",
            "score",
            str(score),
            "--transport",
            "iox2",
            "--iox2-prefix",
            p,
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    procs.append(notes)
    speeds = []
    for q in pitches:
        # The default [music] mapping (see test_inputs_over_shared_memory_are_validated).
        want = 4.0 + (q - 48.0) / (84.0 - 48.0) * (14.0 - 4.0)
        d = wait_density(reader, lambda d: d.pump_speed == pytest.approx(want, rel=1e-5))
        speeds.append(d.pump_speed)
        assert d.rejected_inputs == 0
    _, err = notes.communicate(timeout=30)
    assert notes.returncode == 0, err
    assert "1 subscriber" in err, f"the publisher found the node: {err}"
    assert speeds == sorted(speeds)


INPUTS_LINE = r"inputs: (\d+) accepted, (\d+) rejected, (\d+) lost before the node read them"


def test_a_flood_from_python_is_accounted_for(procs, node_config, tmp_path):
    """Issue 17: a publisher that outruns the node's 16-sample queue loses samples, and
    iceoryx2 says nothing. The node counts them from the publishers' sequence numbers
    (InputHeader): what the node accepted, rejected and lost adds up to what was sent,
    exactly, since the publisher stays until the node has read its last sample."""
    import re

    p = prefix()
    log = tmp_path / "node.log"
    with open(log, "w") as out:
        node = subprocess.Popen(
            [
                str(FOUNTAIN), "run", "--scene", str(SCENE), "--node-config", str(node_config),
                "--iox2-prefix", p,
            ],
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    procs.append(node)
    reader = peer.Reader(p)
    writer = peer.Writer(p)
    reader.next_sample()
    sent = 0
    for burst in range(30):
        for i in range(100):
            # Every other one invalid (a NaN speed); the valid ones hold the pump.
            writer.send_pump(1, float("nan") if i % 2 else 1.0 + i * 0.01)
            sent += 1
        time.sleep(0.02)
    # The node reads the last 16 within a step or two; let it, then stop it while the
    # writer is still there (a publisher that goes takes its unread samples with it).
    time.sleep(2.0)
    assert node.poll() is None
    stop(node)
    text = log.read_text()
    m = re.search(INPUTS_LINE, text)
    assert m, text[-3000:]
    accepted, rejected, dropped = map(int, m.groups())
    print(f"iox2 flood: {sent} sent, {accepted} accepted, {rejected} rejected, {dropped} dropped")
    assert "panicked" not in text
    assert dropped > 0, "the flood outran the node's queue, but no loss was counted"
    assert accepted + rejected + dropped == sent, (accepted, rejected, dropped, sent)
    # The rate-limited warning names the input and the reason.
    assert f"on {p}/pump lost before the node read them (queue overflow" in text, text[-3000:]
