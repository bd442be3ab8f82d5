"""`make demo`: start the simulator node as users would (`ros2 run robocap_sim node`) and print what it publishes.

Every ROS process here keeps discovery on loopback in its own domain.
"""

import argparse
import os
import sys
import time
from dataclasses import dataclass, field

import rclpy
from rclpy.node import Node
from robocap_msgs_py.conversions import image_to_array, joint_state_to_array, json_string_to_dict, stamp_to_ns
from robocap_msgs_py.qos import EVENT_QOS, SENSOR_QOS
from robocap_msgs_py.ros2_run import RunningNode, loopback_environment, ros_args
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import String

from robocap_msgs_py import topics


@dataclass
class Tally:
    joint_states: int = 0
    images: int = 0
    first_wall: float | None = None
    last_stamp_ns: int | None = None
    truths: list[dict[str, object]] = field(default_factory=list)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--actions", type=int, default=5, help="actions the simulator performs (default 5)")
    parser.add_argument("--speed", type=float, default=5.0, help="simulated seconds per wall second (default 5)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.actions < 1:
        parser.error("--actions: must be >= 1")

    domain = int(os.environ.get("ROS_DOMAIN_ID", "21"))
    env = loopback_environment(domain)
    os.environ.update(env)
    rclpy.init(domain_id=domain)
    listener = Node("robocap_demo")
    tally = Tally()

    def on_joints(msg: JointState) -> None:
        joint_state_to_array(msg)
        tally.joint_states += 1
        tally.first_wall = tally.first_wall or time.monotonic()
        tally.last_stamp_ns = stamp_to_ns(msg.header.stamp)

    def on_image(msg: Image) -> None:
        image_to_array(msg)
        tally.images += 1

    def on_truth(msg: String) -> None:
        truth = json_string_to_dict(msg)
        tally.truths.append(truth)
        span = (int(truth["end_stamp_ns"]) - int(truth["start_stamp_ns"])) / 1e9  # type: ignore[call-overload]
        print(
            f"[{truth['index']}] {truth['kind']:<10} object={truth['object_name']!s:<13} place={truth['place']:<18}"
            f" {span:5.1f} s of robot time | frames so far: {tally.joint_states} joint states, {tally.images} images",
            flush=True,
        )

    listener.create_subscription(JointState, topics.JOINT_STATES, on_joints, SENSOR_QOS)
    listener.create_subscription(Image, topics.HAND_CAMERA_IMAGE, on_image, SENSOR_QOS)
    listener.create_subscription(String, topics.GROUND_TRUTH, on_truth, EVENT_QOS)

    print(f"robocap demo: simulator, {args.actions} actions at x{args.speed}, ROS_DOMAIN_ID={domain} (loopback)")
    sim = RunningNode(
        "robocap_sim", "node",
        ros_args({"seed": args.seed, "num_actions": args.actions, "speed_factor": args.speed}), env,
    )
    try:
        while sim.poll() is None:
            rclpy.spin_once(listener, timeout_sec=0.1)
        deadline = time.monotonic() + 2.0
        while len(tally.truths) < args.actions and time.monotonic() < deadline:
            rclpy.spin_once(listener, timeout_sec=0.1)
    except KeyboardInterrupt:
        print("interrupted; stopping the simulator")
    finally:
        code = sim.stop()
        listener.destroy_node()
        rclpy.try_shutdown()
    print(
        f"summary: {len(tally.truths)}/{args.actions} actions reported, {tally.joint_states} joint states, "
        f"{tally.images} images received; simulator exit code {code}"
    )
    return 0 if code == 0 and len(tally.truths) == args.actions else 1


if __name__ == "__main__":
    sys.exit(main())
