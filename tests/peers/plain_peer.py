"""An rclpy (Fast DDS) peer as a ROS 2 user runs it: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
and no Fast DDS profile, so it advertises this host's LAN address, not 127.0.0.1. Started
by the tests as its own process (the pytest process loads tests/peers/fastdds_localhost.xml,
read once per process). It counts /fountain/density, sends one manual pump command, and
prints a JSON line: how many samples arrived and whether the density reported the speed.

    python tests/peers/plain_peer.py --speed 2.5 --seconds 20
"""

import argparse
import json
import os
import time

assert "FASTDDS_DEFAULT_PROFILES_FILE" not in os.environ, "a plain peer has no profile"

import rclpy  # noqa: E402
from fountain_msgs.msg import DensityDiagnostics, PumpCommand  # noqa: E402
from rclpy.node import Node  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--speed", type=float, required=True)
ap.add_argument("--seconds", type=float, default=20.0)
a = ap.parse_args()

rclpy.init()
node = Node("plain_peer")
density = []
node.create_subscription(DensityDiagnostics, "/fountain/density", density.append, 10)
pump = node.create_publisher(PumpCommand, "/fountain/pump", 10)
sent = False
seen = False
end = time.monotonic() + a.seconds
while time.monotonic() < end and not seen:
    rclpy.spin_once(node, timeout_sec=0.05)
    if not sent and len(density) >= 20 and pump.get_subscription_count() > 0:
        pump.publish(PumpCommand(mode=PumpCommand.MODE_MANUAL, speed=a.speed, jitter=0.0))
        sent = True
    seen = sent and abs(density[-1].pump_speed - a.speed) < 1e-6
print(json.dumps({"density": len(density), "pump_seen": seen}), flush=True)
node.destroy_node()
rclpy.shutdown()
