"""An rclpy (Fast DDS) subscriber of /fountain/points with the default (Reliable,
keep-last 10) QoS, run as its own process so a test can kill it with SIGKILL: it prints
`ready` once it has received `--clouds` clouds, then keeps spinning until killed (SIGINT: a clean exit).

    python tests/peers/points_reader.py --clouds 5
"""

import argparse

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

ap = argparse.ArgumentParser()
ap.add_argument("--clouds", type=int, default=5)
ap.add_argument("--topic", default="/fountain/points")
a = ap.parse_args()

rclpy.init()
node = Node("points_reader")
got = []
node.create_subscription(PointCloud2, a.topic, lambda m: got.append(len(m.data)), 10)
said = False
try:
    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.05)
        if not said and len(got) >= a.clouds:
            print(f"ready {len(got)} clouds of {got[-1]} bytes", flush=True)
            said = True
except KeyboardInterrupt:  # SIGINT: a clean exit (the participant says goodbye)
    pass
node.destroy_node()
rclpy.try_shutdown()
