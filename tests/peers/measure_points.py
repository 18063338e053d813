"""Benchmark (not a test): frames/s and latency of /fountain/points as an rclpy subscriber
sees them. Latency is the cloud's arrival minus the arrival of /fountain/density of the
same step (published just before it, ~100 bytes): what the cloud's size adds.

    . target/peers-env.sh; ROS_DOMAIN_ID=42 target/debug/fountain run --scene config/falling_cube.toml [--points-rate 0] &
    python tests/peers/measure_points.py --seconds 20
"""

import argparse
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault(
    "FASTDDS_DEFAULT_PROFILES_FILE", str(Path(__file__).with_name("fastdds_localhost.xml"))
)

import rclpy  # noqa: E402
from fountain_msgs.msg import DensityDiagnostics  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--seconds", type=float, default=20.0)
a = ap.parse_args()
rclpy.init()
n = Node("measure_points")
density_at = {}
clouds = []
steps = []


def on_density(m):
    key = (m.header.stamp.sec, m.header.stamp.nanosec)
    density_at[key] = time.monotonic()
    steps.append((time.monotonic(), m.step, m.step_time, m.real_time_factor))


def on_cloud(m):
    clouds.append((time.monotonic(), (m.header.stamp.sec, m.header.stamp.nanosec), m.width))


n.create_subscription(DensityDiagnostics, "/fountain/density", on_density, 10)
n.create_subscription(PointCloud2, "/fountain/points", on_cloud, 10)
end = time.monotonic() + a.seconds
while time.monotonic() < end:
    rclpy.spin_once(n, timeout_sec=0.05)
# Skip the first seconds (discovery, first fragments).
t0 = clouds[0][0] + 2.0 if clouds else 0
window = [c for c in clouds if c[0] >= t0]
lat = [1e3 * (t - density_at[k]) for t, k, _ in window if k in density_at]
span = (window[-1][0] - window[0][0]) if len(window) > 1 else float("nan")
st = [s for s in steps if s[0] >= t0]
print(f"clouds received: {len(clouds)} ({window[-1][2] if window else 0} points each)")
print(f"clouds/s: {(len(window) - 1) / span:.2f}")
print(f"steps/s seen on /fountain/density: {(len(st) - 1) / (st[-1][0] - st[0][0]):.2f}")
if lat:
    print(
        f"cloud latency over density, ms: median {statistics.median(lat):.1f}, "
        f"p90 {sorted(lat)[int(0.9 * len(lat))]:.1f}, max {max(lat):.1f}"
    )
print(f"mean step_time (s): {statistics.mean(s[2] for s in st):.4f}; last rtf {st[-1][3]:.3f}")
