"""A trivial rclpy service of the node's type (reassembly_interfaces/srv/Reassemble) that answers
every request at once with an empty response: the bare transport the load generator
(tests/benches/node_load.rs) compares the node with.
  usage: trivial_service.py [NAME]   (default /trivial/reassemble; domain from ROS_DOMAIN_ID)"""
import sys

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from reassembly_interfaces.srv import Reassemble


def main():
    name = sys.argv[1] if len(sys.argv) > 1 else "/trivial/reassemble"
    rclpy.init()
    node = rclpy.create_node("trivial_service")
    qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                     history=HistoryPolicy.KEEP_LAST, depth=10)

    def answer(_request, response):
        response.success = True
        return response

    node.create_service(Reassemble, name, answer, qos_profile=qos)
    print("trivial service ready", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass


if __name__ == "__main__":
    main()
