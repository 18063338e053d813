"""The peer soak (issue 17): `fountain run --as-fast-as-possible --steps N` while rclpy
(Fast DDS) peers attach, read and go away, every other one killed with SIGKILL, and a
flooder sends invalid pump commands, notes and parameter sets and asks for 40 parameters
at a time (fragmented replies). Prints the figures (steps, node RSS at start and end,
invalid inputs sent, rejected and lost before the node read them, samples dropped for
full readers, readers killed, calls answered);
memory must stay flat and the node must finish its steps and exit 0.

CI budget: 2,000 steps (about a minute). The issue's soak:
`FOUNTAIN_PEER_SOAK_STEPS=100000 python -m pytest -q -s -p no:cacheprovider
tests/peers/test_soak_peers.py`.
"""

import json
import math
import os
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

from fountain_msgs.msg import DensityDiagnostics, Note, PumpCommand
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters

HERE = Path(__file__).resolve().parent
STEPS = int(os.environ.get("FOUNTAIN_PEER_SOAK_STEPS", "2000"))
# RSS warms up early in this churn (allocator arenas, discovery entries of peers whose
# lease has not run out), then stays flat: in a 20,000-step run, 23 MB at start, 31.6 MB
# at step 1,700, 33.0 at step 10,000, 33.3 at the end (36.2 at most). So the second half
# of a run may grow by RSS_HALF_SLACK_MB, the whole run from its first tenth by
# RSS_SLACK_MB. A reader's samples kept until its lease runs out (issue 17, case 6)
# cost 2.4 MB/s; received samples pinning 256 KB receive chunks, 40 MB in 2,000 steps.
RSS_HALF_SLACK_MB = 5.0
RSS_SLACK_MB = 16.0


def rss_mb(pid):
    """The process's resident memory, MB; None once it has exited (a zombie has no
    VmRSS): the node may finish its steps between the loop's check and this read."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except FileNotFoundError:
        pass
    return None


def test_the_node_stays_flat_while_dds_peers_attach_die_and_flood(start_node, ros):
    node = start_node("--as-fast-as-possible", "--steps", str(STEPS))
    density = ros.collect(DensityDiagnostics, "/fountain/density")
    pump = ros.node.create_publisher(PumpCommand, "/fountain/pump", 10)
    note = ros.node.create_publisher(Note, "/fountain/note", 10)
    get = ros.node.create_client(GetParameters, "/fountain/get_parameters")
    set_ = ros.node.create_client(SetParameters, "/fountain/set_parameters")
    ros.spin_until(lambda: density, what="density")
    ros.spin_until(
        lambda: pump.get_subscription_count() and note.get_subscription_count(),
        what="the node's subscriptions",
    )
    ros.spin_until(lambda: get.service_is_ready() and set_.service_is_ready(), what="services")

    names = ["pump_speed", "solver_iterations", "points_rate_hz", "use_sim_time"] * 10
    bad_set = SetParameters.Request(
        parameters=[
            Parameter(
                name="pump_speed",
                value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="fast"),
            )
        ]
    )
    sent = {"pump": 0, "note": 0, "parameter": 0}
    calls, answered, refused = [], 0, 0
    readers = {"started": 0, "killed": 0, "exited": 0}
    reader = None
    rss = []  # (step, MB)
    deadline = time.monotonic() + 120.0 + STEPS / 10.0
    last_sample = 0.0
    try:
        while node.proc.poll() is None and time.monotonic() < deadline:
            # A reader of /fountain/points: attach, read, go away (SIGKILL every other time).
            if reader is None:
                reader = subprocess.Popen(
                    [sys.executable, str(HERE / "points_reader.py"), "--clouds", "3"],
                    stdout=subprocess.PIPE,
                    text=True,
                )
                readers["started"] += 1
            elif select.select([reader.stdout], [], [], 0)[0]:
                reader.stdout.readline()
                if readers["started"] % 2:
                    reader.send_signal(signal.SIGKILL)
                    readers["killed"] += 1
                else:
                    reader.send_signal(signal.SIGINT)
                    readers["exited"] += 1
                reader.wait(timeout=10)
                reader = None
            # The flood: invalid commands, notes and parameter values; large replies.
            for i in range(20):
                pump.publish(PumpCommand(mode=PumpCommand.MODE_MANUAL, speed=math.nan))
                note.publish(Note(pitch=200.0 + i, loudness=1.0, duration=0.0))
            sent["pump"] += 20
            sent["note"] += 20
            if len(calls) < 8:
                calls.append(("get", get.call_async(GetParameters.Request(names=names))))
                calls.append(("set", set_.call_async(bad_set)))
                sent["parameter"] += 1
            ros.executor.spin_once(timeout_sec=0.01)
            for kind, f in [c for c in calls if c[1].done()]:
                r = f.result()
                if kind == "get":
                    assert len(r.values) == len(names)
                else:
                    refused += not r.results[0].successful
                answered += 1
            calls = [c for c in calls if not c[1].done()]
            now = time.monotonic()
            if now - last_sample >= 1.0 and density:
                mb = rss_mb(node.proc.pid)
                if mb is None:
                    break
                rss.append((density[-1].step, mb))
                last_sample = now
        # The loop also ends when the node's RSS is gone: it is exiting, but may not be
        # reapable yet (its memory goes before it becomes a zombie). A 10^5-step run
        # failed here once, a moment after the node had logged its last line.
        try:
            node.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            pass
        assert node.proc.poll() is not None, f"the node did not finish {STEPS} steps in time"
    finally:
        if reader is not None and reader.poll() is None:
            reader.kill()
            reader.wait(timeout=10)
    code = node.stop()
    out = node.output()
    assert code == 0, out[-3000:]
    assert "panicked" not in out, out[-3000:]
    m = re.search(r"stopped after (\d+) steps \(.*?(\d+) inputs rejected\)", out)
    assert m, out[-3000:]
    steps, rejected = int(m.group(1)), int(m.group(2))
    d = re.search(r"(\d+) samples dropped for full readers", out)
    dropped = int(d.group(1)) if d else None
    # What the node counted of its pump and note inputs (issue 17): accepted, rejected,
    # and lost before it read them (the gaps in each writer's sequence numbers).
    c = re.search(r"inputs: (\d+) accepted, (\d+) rejected, (\d+) lost before the node read them", out)
    assert c, out[-3000:]
    accepted, _, lost = map(int, c.groups())
    assert rss, "no RSS sample: the node finished within its first second"
    start = [mb for step, mb in rss if step >= STEPS // 10] or [rss[-1][1]]
    half = [mb for step, mb in rss if step >= STEPS // 2] or [rss[-1][1]]
    figures = {
        "steps": steps,
        "rss_start_mb": round(start[0], 1),
        "rss_half_mb": round(half[0], 1),
        "rss_end_mb": round(rss[-1][1], 1),
        "rss_max_mb": round(max(mb for _, mb in rss), 1),
        "rss_by_step": [(step, round(mb, 1)) for step, mb in rss[:: max(1, len(rss) // 10)]],
        "sent_invalid": sent,
        "rejected": rejected,
        # Invalid pump commands and notes that never reached the node: the node's
        # subscriptions keep the last 10 unread, the flood outruns them. Counted by the
        # node now (before issue 17's counters only this difference could be given).
        "accepted": accepted,
        "lost_before_read": lost,
        # Pump commands and notes neither rejected nor counted lost: those a writer sent
        # before the node's first take of it (that take sets where counting starts), and
        # those sent after the node's last poll (the flood stops when it sees the node
        # exit). The refused parameter sets are answered, not counted as inputs.
        "unaccounted": sent["pump"] + sent["note"] - rejected - lost,
        "dropped_for_full_readers": dropped,
        "readers": readers,
        "calls_answered": answered,
        "bad_sets_refused": refused,
    }
    print("peer soak:", json.dumps(figures))
    assert steps == STEPS
    assert readers["killed"] >= 2 and readers["exited"] >= 1, figures
    assert rejected > 0 and answered > 0 and refused > 0, figures
    # Every invalid input that reached the node was refused, and the ones the queues
    # overwrote are counted: together they are what was sent, but for the "unaccounted"
    # ones above (698 of 659,800 in a 2,000-step run).
    total = sent["pump"] + sent["note"]
    assert accepted == 0 and lost > 0, figures
    assert 0 <= figures["unaccounted"] <= max(2000, total // 100), figures
    assert rss[-1][1] - half[0] < RSS_HALF_SLACK_MB, figures
    assert rss[-1][1] - start[0] < RSS_SLACK_MB, figures
