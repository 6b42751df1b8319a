"""A MuJoCo robot on ROS 2 topics, standing in for hardware (and a template for a real robot's driver).

    ros2 run rswa_sim mujoco_robot --ros-args -p model:=InvertedPendulum -r __ns:=/robot0

Publishes sensor_msgs/JointState on `joint_states` (every joint's position and velocity), applies
actuator commands from `command` (std_msgs/Float64MultiArray, or trajectory_msgs/JointTrajectory:
the first point's positions, one per actuated joint, as actuator controls), and offers
std_srvs/Trigger `reset`. rate > 0: a control loop at that rate (1/dt is real time), holding the
newest command; rate 0: lockstep, one control period per command, as fast as commands come.
life_log: a file this process appends a JSON line to for every state before it publishes it (its
life, the process's start in ns; n; the cause: start, step or reset; positions and velocities), so
that a recording can be checked against what the robot did in each life.
"""

from __future__ import annotations

import json
import sys
import threading
import time

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.service_introspection import ServiceIntrospectionState
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from rswa_ros.node import node_main, spin_until
from rswa_ros.params import Param, declare_parameters

from .robot import MODELS, CommandError, SimRobot

STATE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# What most sensor and joint-state drivers offer (rclpy's qos_profile_sensor_data): best effort, volatile.
SENSOR_DATA_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
STATE_QOS_BY_RELIABILITY = {"reliable": STATE_QOS, "best_effort": SENSOR_DATA_QOS}
COMMAND_TYPES = {"std_msgs/msg/Float64MultiArray": Float64MultiArray,
                 "trajectory_msgs/msg/JointTrajectory": JointTrajectory}
PARAMETERS = {
    "model": ("InvertedPendulum", f"one of {', '.join(MODELS)} (Gymnasium's v5 XML)"),
    "rate": Param(-1.0, "control loop Hz (-1: real time, 1/dt; 0: lockstep, a period per command)",
                  range=(-1.0, 100_000.0), dynamic=True),
    "seed": (0, "reset noise seed"),
    "command_type": Param("std_msgs/msg/Float64MultiArray", "the command topic's type", choices=tuple(COMMAND_TYPES)),
    "life_log": ("", "a JSON-lines file of every state this life publishes ('': none)"),
    "publish_clock": (False, "publish /clock, the sim's own time (dt a step, from 0), and stamp the states with "
                             "it: nodes on use_sim_time then keep the sim's time, whatever its speed"),
    "state_reliability": Param("reliable", "joint_states' QoS: reliable (a latched history of 1000), or "
                                           "best_effort (a sensor driver's: volatile, depth 5)",
                               choices=tuple(STATE_QOS_BY_RELIABILITY)),
}


class RobotNode(Node):
    def __init__(self, stop: threading.Event):
        super().__init__("rswa_mujoco_robot")
        p = declare_parameters(self, PARAMETERS, lambda values: self.set_rate(values["rate"]))
        self.stop = stop
        self.robot = SimRobot(p["model"], p["seed"])
        self.robot.reset()
        self.command = [0.0] * self.robot.num_actuators
        self.bad_command = ""
        self.life, self.published = time.time_ns(), 0
        self.life_log = open(p["life_log"], "a", buffering=1) if p["life_log"] else None  # a line survives SIGKILL
        self.lock = threading.Lock()  # the reset service and the command callback or timer
        # Its own time (publish_clock): dt a step from 0, on /clock; its node clock then follows it, so
        # that the reset's service events are stamped in the sim's time too. The loop's timer is steady.
        self.steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self.sim_ns, self.dt_ns = 0, round(self.robot.dt * 1e9)
        self.clock_pub = None
        if p["publish_clock"]:
            self.clock_pub = self.create_publisher(Clock, "/clock", QoSProfile(depth=1))
            self.set_parameters([Parameter("use_sim_time", value=True)])
            self.clock_pub.publish(Clock(clock=Time(nanoseconds=self.sim_ns).to_msg()))
        # A deep, latched history: a slow reader (a logger, a bag) loses nothing a reliable writer would
        # overwrite, and a late one gets the recent states (the topic env reads it latched, and awaits them).
        self.state_pub = self.create_publisher(JointState, "joint_states",
                                               STATE_QOS_BY_RELIABILITY[p["state_reliability"]])
        self.create_subscription(COMMAND_TYPES[p["command_type"]], "command", self.on_command, 10)
        reset = self.create_service(Trigger, "reset", self.on_reset)
        # Its calls go out on reset/_service_event, as rosbag2 records them: a bag of this robot then
        # says where each episode began (`rswa bag transitions`).
        reset.configure_introspection(self.get_clock(), QoSProfile(depth=100), ServiceIntrospectionState.METADATA)
        self.timer = None
        self.set_rate(p["rate"], log=False)
        self.publish_state("start")
        self.get_logger().info(f"{p['model']}: joints {self.robot.joint_names}, {self.robot.num_actuators} actuators, "
                               f"{self.rate_text}, dt {self.robot.dt:g} s")

    def set_rate(self, rate: float, log: bool = True) -> None:
        """The control loop's rate: at start-up, and at once when `ros2 param set` changes it."""
        rate = 1.0 / self.robot.dt if rate < 0 else rate
        with self.lock:
            if self.timer is not None:
                self.destroy_timer(self.timer)
            self.lockstep = rate == 0
            self.timer = None if self.lockstep else self.create_timer(1.0 / rate, self.tick, clock=self.steady)
            self.rate_text = "lockstep" if self.lockstep else f"{rate:g} Hz"
        if log:
            self.get_logger().info(f"control loop now {self.rate_text}")

    def on_command(self, msg) -> None:
        values = list(msg.data) if isinstance(msg, Float64MultiArray) else \
            (list(msg.points[0].positions) if msg.points else [])
        with self.lock:
            try:
                self.command = self.robot.check_command(values)
                if self.lockstep:
                    self.step_sim(self.command)
                    self.publish_state("step")
                self.bad_command = ""
            except CommandError as e:
                if str(e) != self.bad_command:  # once until a good command comes
                    self.get_logger().error(f"refused a command on {self.resolve_topic_name('command')}: {e}; "
                                            "holding the last good one")
                self.bad_command = str(e)

    def tick(self) -> None:
        with self.lock:
            self.step_sim(self.command)
            self.publish_state("step")

    def step_sim(self, command) -> None:
        """One control period of the physics, and of the sim's clock where it publishes one."""
        self.robot.step(command)
        self.sim_ns += self.dt_ns
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=Time(nanoseconds=self.sim_ns).to_msg()))

    def on_reset(self, request, response):
        with self.lock:
            self.robot.reset()
            self.command = [0.0] * self.robot.num_actuators
            self.publish_state("reset")
            if self.timer is not None:  # the next state a whole control period after the reset's
                self.timer.reset()
        response.success, response.message = True, "reset"
        return response

    def publish_state(self, cause: str) -> None:
        msg = JointState()
        msg.header.stamp = (Time(nanoseconds=self.sim_ns) if self.clock_pub is not None
                            else self.get_clock().now()).to_msg()
        msg.name = self.robot.joint_names
        msg.position = position = self.robot.joint_positions().tolist()
        msg.velocity = velocity = self.robot.joint_velocities().tolist()
        if self.life_log is not None:  # before the publish: a state a reader got is always in the log
            self.life_log.write(json.dumps({"life": self.life, "n": self.published, "cause": cause,
                                            "position": position, "velocity": velocity}) + "\n")
        self.published += 1
        self.state_pub.publish(msg)

    def run(self) -> None:
        spin_until(self, self.stop)

    def close(self) -> None:
        if self.life_log is not None:
            self.life_log.close()


def main(args=None) -> int:
    return node_main("rswa-mujoco-robot", RobotNode, args)


if __name__ == "__main__":
    sys.exit(main())
