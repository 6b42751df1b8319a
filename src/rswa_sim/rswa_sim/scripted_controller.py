"""A scripted controller for the InvertedPendulum robot node, with noise: what drives the robot while
its topics are recorded, as an operator's script or a teleoperator would (docs/robots.md,
"From a robot's bag to a seeded run").

    ros2 run rswa_sim scripted_controller --ros-args -r __ns:=/robot0 -p noise:=1.5

On each joint state it sends gains . [slider, hinge, slider velocity, hinge velocity] plus Gaussian
noise of std `noise`, clipped to the actuator's range; when the pole falls (hinge past 0.2 rad) it
calls the robot's reset service and waits for it. It exits after `episodes` episodes (0: never).
"""

from __future__ import annotations

import sys
import threading

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from rswa_ros.node import node_main, spin_until
from rswa_ros.params import declare_parameters

JOINTS = ("slider", "hinge")
PARAMETERS = {
    "gains": ([1.0, 10.0, 1.0, 2.0], "state feedback on slider, hinge, slider velocity, hinge velocity"),
    "noise": (1.5, "std of the Gaussian noise added to each command"),
    "seed": (0, "noise seed"),
    "episodes": (0, "episodes to run before exiting (0: never)"),
    "limit": (3.0, "the actuator's range: commands are clipped to +-limit"),
}


class ScriptedController(Node):
    def __init__(self, stop: threading.Event):
        super().__init__("rswa_scripted_controller")
        p = declare_parameters(self, PARAMETERS)
        if len(p["gains"]) != 4:
            raise ValueError(f"gains has {len(p['gains'])} values, not 4")
        self.stop, self.gains, self.noise, self.limit = stop, np.asarray(p["gains"]), p["noise"], p["limit"]
        self.rng = np.random.default_rng(p["seed"])
        self.episodes_left, self.episode, self.resetting = p["episodes"], 0, False
        self.command_pub = self.create_publisher(Float64MultiArray, "command", 10)
        self.reset_client = self.create_client(Trigger, "reset")
        self.create_subscription(JointState, "joint_states", self.on_state, 10)

    def on_state(self, msg: JointState) -> None:
        if self.resetting or JOINTS[1] not in msg.name:
            return
        index = [list(msg.name).index(j) for j in JOINTS]
        obs = np.asarray([msg.position[i] for i in index] + [msg.velocity[i] for i in index])
        if abs(obs[1]) > 0.2:
            self.reset()
            return
        action = float(np.clip(self.gains @ obs + self.noise * self.rng.standard_normal(), -self.limit, self.limit))
        self.command_pub.publish(Float64MultiArray(data=[action]))

    def reset(self) -> None:
        self.episode += 1
        if self.episodes_left and self.episode > self.episodes_left:
            self.stop.set()
            return
        self.resetting = True
        self.reset_client.call_async(Trigger.Request()).add_done_callback(self.on_reset)

    def on_reset(self, _future) -> None:
        self.resetting = False

    def run(self) -> None:
        if not self.reset_client.wait_for_service(timeout_sec=30.0):
            print(f"rswa-scripted-controller: no reset service {self.reset_client.srv_name} within 30 s "
                  "(is the robot running?)", file=sys.stderr)
            return
        self.reset()
        spin_until(self, self.stop)

    def close(self) -> None:
        pass


def main(args=None) -> int:
    return node_main("rswa-scripted-controller", ScriptedController, args)


if __name__ == "__main__":
    sys.exit(main())
