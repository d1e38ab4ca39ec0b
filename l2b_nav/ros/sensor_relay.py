"""sensor_relay: crowd_sim's ground truth re-published the way a robot's sensors deliver it.

A stand-in for a robot's odometry and people detector, for trying the policy node as it runs on a
robot (README "On a robot"): crowd_sim runs in realtime mode with its outputs remapped under ``sim/``
(and its /clock away), and this node re-publishes them on wall-clock stamps at rates of its own:

- ``odom`` at ``odom_rate`` Hz (default 50), position extrapolated from the latest simulated step
  at the robot's velocity, yaw and body-frame twist as crowd_sim publishes them;
- ``humans`` at ``humans_rate`` Hz (default 10), positions extrapolated likewise, with or without
  the vx, vy / id / radius fields (``velocities``, ``ids``, ``radius``: a leg detector has none);
- ``goal`` once per episode (latched), stamped on arrival.

All three are relabelled to ``frame_id`` when it is set. Inputs older than ``input_timeout`` (wall)
are not re-published: a dead simulator looks like dead sensors. Meant for crowd_sim at
real_time_factor 1 (stamps and velocities are in wall seconds). Run it with
``python -m l2b_nav.ros.sensor_relay --ros-args -p velocities:=false``.
"""
from __future__ import annotations

import sys
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node

from l2b_nav.ros import conversions as conv
from l2b_nav.ros.crowd_sim_node import BODY_FRAME, LATCHED_QOS, OBS_QOS
from l2b_nav.ros.params import Spec, declare
from l2b_nav.ros.spin import run_node

NODE_NAME = "sensor_relay"

SPECS: dict[str, Spec] = {
    "odom_rate": Spec(float, "odometry rate [Hz, wall]", 0.5, 1000.0),
    "humans_rate": Spec(float, "pedestrian cloud rate [Hz, wall]", 0.5, 1000.0),
    "velocities": Spec(bool, "publish vx, vy per pedestrian (false: x, y only, like a leg detector)"),
    "ids": Spec(bool, "publish an id per pedestrian (false: the policy associates by nearest neighbour)"),
    "radius": Spec(bool, "publish a radius per pedestrian (false: the policy's default_human_radius)"),
    "frame_id": Spec(str, "relabel odom, humans and goal to this frame ('' = keep crowd_sim's)"),
    "extrapolate": Spec(bool, "move positions forward from crowd_sim's last step to the publication time at "
                              "their velocities, stamped now (false: the step's positions, stamped with the wall "
                              "time they arrived)"),
    "input_timeout": Spec(float, "wall seconds after which crowd_sim's last message is no longer re-published",
                          0.01, 60.0),
}
DEFAULTS = {"odom_rate": 50.0, "humans_rate": 10.0, "velocities": True, "ids": True, "radius": True,
            "frame_id": "", "extrapolate": True, "input_timeout": 0.5}


class SensorRelay(Node):
    """sim/{humans,odom,goal} -> {humans,odom,goal} on wall stamps at their own rates."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        self.p = declare(self, SPECS, DEFAULTS)
        self.pub_humans = self.create_publisher(conv.PointCloud2, "humans", OBS_QOS)
        self.pub_odom = self.create_publisher(conv.Odometry, "odom", OBS_QOS)
        self.pub_goal = self.create_publisher(conv.PoseStamped, "goal", LATCHED_QOS)
        self.sim_humans = self.sim_odom = None  # (arrival wall s, data, frame)
        self.create_subscription(conv.PointCloud2, "sim/humans", self._on_humans, OBS_QOS)
        self.create_subscription(conv.Odometry, "sim/odom", self._on_odom, OBS_QOS)
        self.create_subscription(conv.PoseStamped, "sim/goal", self._on_goal, LATCHED_QOS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / self.p["odom_rate"], self._publish_odom, clock=steady)
        self.create_timer(1.0 / self.p["humans_rate"], self._publish_humans, clock=steady)
        self.published = {"odom": 0, "humans": 0, "goal": 0}
        self.get_logger().info(f"odom {self.p['odom_rate']:g} Hz, humans {self.p['humans_rate']:g} Hz "
                               f"(velocities={self.p['velocities']}, ids={self.p['ids']}, radius={self.p['radius']})")

    def _frame(self, frame: str) -> str:
        return self.p["frame_id"] or frame

    def _header(self, frame: str, arrival: float | None = None):
        now = self.get_clock().now()
        if arrival is not None and not self.p["extrapolate"]:  # stamped with the time the data was current
            now = now - Duration(nanoseconds=int((time.monotonic() - arrival) * 1e9))
        return conv.Header(stamp=now.to_msg(), frame_id=self._frame(frame))

    def _on_humans(self, msg) -> None:
        det = conv.cloud_to_detections(msg)  # crowd_sim's own clouds: well-formed
        self.sim_humans = (time.monotonic(), det, msg.header.frame_id)

    def _on_odom(self, msg) -> None:
        self.sim_odom = (time.monotonic(), (*conv.odom_to_robot(msg), msg.twist.twist.angular.z), msg.header.frame_id)

    def _on_goal(self, msg) -> None:
        out = conv.goal_to_pose(conv.pose_to_goal(msg), self._header(msg.header.frame_id))
        self.pub_goal.publish(out)
        self.published["goal"] += 1

    def _fresh(self, item) -> float | None:
        """Seconds since ``item`` arrived, or None when there is none or it is too old."""
        if item is None:
            return None
        age = time.monotonic() - item[0]
        return age if age <= self.p["input_timeout"] else None

    def _publish_odom(self) -> None:
        age = self._fresh(self.sim_odom)
        if age is None:
            return
        arrival, (pos, vel, yaw, omega), frame = self.sim_odom
        if not self.p["extrapolate"]:
            age = 0.0
        self.pub_odom.publish(conv.robot_to_odom(pos + vel * age, vel, self._header(frame, arrival), yaw + omega * age,
                                                 BODY_FRAME, omega))
        self.published["odom"] += 1

    def _publish_humans(self) -> None:
        age = self._fresh(self.sim_humans)
        if age is None:
            return
        arrival, det, frame = self.sim_humans
        vel = det.vel if det.vel is not None else np.zeros_like(det.xy)
        if not self.p["extrapolate"]:
            age = 0.0
        self.pub_humans.publish(conv.detections_to_cloud(
            det.xy + vel * age, self._header(frame, arrival), vel=vel if self.p["velocities"] else None,
            radius=det.radius if self.p["radius"] else None, ids=det.ids if self.p["ids"] else None))
        self.published["humans"] += 1


def main(args: list[str] | None = None) -> int:
    return run_node(NODE_NAME, SensorRelay, args)


if __name__ == "__main__":
    sys.exit(main())
