"""An rclpy (Fast DDS) subscriber of /fountain/points with the default (Reliable,
keep-last 10) QoS, run as its own process so a test can kill it with SIGKILL: it prints
`ready` once it has received `--clouds` clouds, then keeps spinning until killed (SIGINT:
a clean exit).

    python tests/peers/points_reader.py --clouds 5
"""

import argparse
import signal

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import PointCloud2

ap = argparse.ArgumentParser()
ap.add_argument("--clouds", type=int, default=5)
ap.add_argument("--topic", default="/fountain/points")
a = ap.parse_args()

# SIGINT ends the loop below (a clean exit: the participant says goodbye); rclpy's own
# handler would raise inside spin_once.
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
stop = []
signal.signal(signal.SIGINT, lambda *_: stop.append(True))
node = Node("points_reader")
got = []
node.create_subscription(PointCloud2, a.topic, lambda m: got.append(len(m.data)), 10)
said = False
while not stop:
    rclpy.spin_once(node, timeout_sec=0.05)
    if not said and len(got) >= a.clouds:
        print(f"ready {len(got)} clouds of {got[-1]} bytes", flush=True)
        said = True
node.destroy_node()
rclpy.try_shutdown()
