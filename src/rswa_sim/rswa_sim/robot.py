"""A MuJoCo model stepped as Gymnasium's v5 envs step it (same XML, frame skip and reset noise), but
seen as a robot sees itself: named joints with positions and velocities, and actuator commands.
No ROS here; robot_node.py puts it on topics."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np


@dataclass(frozen=True)
class Model:
    xml: str
    frame_skip: int
    qpos_noise: float  # uniform +-: Gymnasium's reset_noise_scale
    qvel_noise: float
    qvel_normal: bool = False  # HalfCheetah draws its qvel noise from a normal


MODELS = {  # Gymnasium's InvertedPendulum-v5, Hopper-v5, HalfCheetah-v5
    "InvertedPendulum": Model("inverted_pendulum.xml", 2, 0.01, 0.01),
    "Hopper": Model("hopper.xml", 4, 5e-3, 5e-3),
    "HalfCheetah": Model("half_cheetah.xml", 5, 0.1, 0.1, qvel_normal=True),
}


class CommandError(ValueError):
    """A command the robot cannot apply; the message says why."""


class SimRobot:
    def __init__(self, name: str, seed: int = 0):
        if name not in MODELS:
            raise ValueError(f"unknown model {name!r}; known: {', '.join(MODELS)}")
        import gymnasium

        self.spec = MODELS[name]
        xml = Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / self.spec.xml
        self.model = mujoco.MjModel.from_xml_path(str(xml))
        self.data = mujoco.MjData(self.model)
        self.rng = np.random.default_rng(seed)
        kinds = self.model.jnt_type
        if np.any((kinds != mujoco.mjtJoint.mjJNT_HINGE) & (kinds != mujoco.mjtJoint.mjJNT_SLIDE)):
            raise ValueError(f"{name}: only hinge and slide joints map to JointState")
        self.joint_names = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(self.model.njnt)]
        self._qpos, self._qvel = self.model.jnt_qposadr.copy(), self.model.jnt_dofadr.copy()
        self.ctrl_low, self.ctrl_high = self.model.actuator_ctrlrange.T.copy()
        self.dt = self.model.opt.timestep * self.spec.frame_skip

    @property
    def num_actuators(self) -> int:
        return self.model.nu

    def reset(self) -> None:
        s, m = self.spec, self.model
        qpos = m.qpos0 + self.rng.uniform(-s.qpos_noise, s.qpos_noise, m.nq)
        noise = s.qvel_noise * self.rng.standard_normal(m.nv) if s.qvel_normal else \
            self.rng.uniform(-s.qvel_noise, s.qvel_noise, m.nv)
        mujoco.mj_resetData(m, self.data)
        self.data.qpos[:], self.data.qvel[:] = qpos, noise
        mujoco.mj_forward(m, self.data)

    def set_state(self, qpos, qvel) -> None:
        self.data.qpos[:], self.data.qvel[:] = qpos, qvel
        mujoco.mj_forward(self.model, self.data)

    def check_command(self, command) -> np.ndarray:
        ctrl = np.asarray(command, np.float64)
        if ctrl.shape != (self.model.nu,):
            raise CommandError(f"a command has {ctrl.size} values, the robot has {self.model.nu} actuators")
        if not np.all(np.isfinite(ctrl)):
            raise CommandError(f"a command is not finite: {ctrl.tolist()}")
        return ctrl

    def step(self, command) -> None:
        """One control period: the command on the actuators for frame_skip physics steps."""
        self.data.ctrl[:] = self.check_command(command)  # MuJoCo clamps to ctrlrange, as a motor driver would
        mujoco.mj_step(self.model, self.data, nstep=self.spec.frame_skip)

    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self._qpos].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.qvel[self._qvel].copy()
