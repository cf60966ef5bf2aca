"""Real 3-D arms from example-robot-data, loaded offline through :class:`~pinavoid.model.Robot`.

The URDF and SRDF paths come from example-robot-data's loader classes (``example_robot_data.robots_loader``), but
the files are parsed by :class:`Robot` with the installed ``share`` folder as package directory, so
``package://example-robot-data/...`` meshes resolve from disk and nothing is ever downloaded. Only robots whose
joints are all 1-DoF revolute/prismatic after the default locking are listed (the Kinova Gen2, the Bravo 7 and
TIAGo have continuous joints, which Pinocchio models with 2 configuration coordinates).

To add a robot: find its loader class in ``example_robot_data.robots_loader``, add an :func:`_entry` below with the
joints to lock (grippers), a reference configuration away from singularities and a task frame, and check it with
``tests/test_robots.py``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from example_robot_data import robots_loader

from ..errors import ConfigError, RobotModelError
from .robot import Robot


@dataclass(frozen=True)
class ExampleRobot:
    """One arm of example-robot-data and how pinavoid uses it.

    Attributes:
        name: registry key, the value of ``robot.model`` in a scenario.
        loader: name of the example-robot-data loader class the paths come from, e.g. ``"PandaLoader"``.
        urdf: URDF path relative to example-robot-data's ``robots`` folder.
        srdf: SRDF path relative to that folder, or None.
        locked_joints: joints held fixed by default (grippers), at their value in ``reference``.
        reference: SRDF ``<group_state>`` used as the default initial configuration q0, or None.
        q0: joint positions [rad] by joint name used for q0 (and to hold locked joints) when ``reference`` is None;
            joints not named keep their neutral value.
        task_frame: default task frame (the tool or hand frame).
        description: one line for listings.
        disabled_pairs: link pairs added to the SRDF's disabled collision pairs (links whose collision shapes
            overlap in every configuration).
    """

    name: str
    loader: str
    urdf: str
    srdf: str | None
    locked_joints: tuple[str, ...]
    reference: str | None
    q0: tuple[tuple[str, float], ...]
    task_frame: str
    description: str
    disabled_pairs: tuple[tuple[str, str], ...] = ()

    def robots_dir(self) -> Path:
        """example-robot-data's installed ``robots`` folder that holds this robot's URDF."""
        try:
            return Path(robots_loader.getModelPath(self.urdf))
        except OSError:
            raise RobotModelError(
                f"robot.model: the installed example-robot-data has no {self.urdf} (robot {self.name!r})"
            ) from None

    def default_q0(self, robot: Robot) -> np.ndarray:
        """Default initial configuration of ``robot`` (loaded from this entry) [rad], shape (nv,).

        The SRDF reference configuration ``reference`` if the robot has it, else ``q0`` over Pinocchio's neutral
        configuration.
        """
        if self.reference is not None and self.reference in robot.reference_configurations:
            return robot.reference_configurations[self.reference].copy()
        return _named_configuration(robot.model, dict(self.q0))


def _named_configuration(model: pin.Model, values: Mapping[str, float]) -> np.ndarray:
    """Neutral configuration of ``model``, shape (nq,), with the 1-DoF joints named in ``values`` set to them."""
    q = np.array(pin.neutral(model), dtype=float)
    for name, value in values.items():
        if model.existJointName(name):
            q[model.joints[model.getJointId(name)].idx_q] = float(value)
    return q


def _entry(
    name: str,
    loader: str,
    *,
    srdf: str | None = None,
    locked_joints: tuple[str, ...] = (),
    reference: str | None = None,
    q0: tuple[tuple[str, float], ...] = (),
    task_frame: str,
    description: str,
    disabled_pairs: tuple[tuple[str, str], ...] = (),
) -> ExampleRobot:
    """Registry entry whose URDF/SRDF paths are read from example-robot-data's loader class ``loader``.

    ``srdf`` (relative to the ``robots`` folder) overrides the loader's SRDF.
    """
    cls = getattr(robots_loader, loader)
    urdf = f"{cls.path}/{cls.urdf_subpath}/{cls.urdf_filename}"
    if srdf is None and cls.srdf_filename:
        srdf = f"{cls.path}/{cls.srdf_subpath}/{cls.srdf_filename}"
    return ExampleRobot(name, loader, urdf, srdf, locked_joints, reference, q0, task_frame, description, disabled_pairs)


# UR arms: no SRDF reference configuration, and all-zero is the stretched (singular) arm; this is the usual "up" pose.
_UR_HOME = (
    ("shoulder_pan_joint", 0.0),
    ("shoulder_lift_joint", -1.5708),
    ("elbow_joint", 1.5708),
    ("wrist_1_joint", -1.5708),
    ("wrist_2_joint", -1.5708),
    ("wrist_3_joint", 0.0),
)

# TALOS left arm: the SRDF's "half_sitting" hangs the arm nearly straight, a singular position (smallest singular
# value of the position Jacobian 0.002 m); this bent-elbow pose has 0.13 m and 3 cm self-clearance.
_TALOS_ARM_READY = (
    ("arm_left_2_joint", 0.2),
    ("arm_left_3_joint", 0.6),
    ("arm_left_4_joint", -1.2),
    ("arm_left_5_joint", -0.1),
    ("arm_left_6_joint", 0.8),
    ("arm_left_7_joint", -0.5),
)

#: The example-robot-data arms pinavoid knows, by ``robot.model`` name.
EXAMPLE_ROBOTS: dict[str, ExampleRobot] = {
    entry.name: entry
    for entry in (
        _entry(
            "panda",
            "PandaLoader",
            locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
            reference="default",
            task_frame="panda_hand_tcp",
            description="Franka Emika Panda, 7-R arm, fingers locked",
        ),
        _entry(
            "xarm7",
            "xArm7Loader",
            reference="hold-up",  # the SRDF's "home" (all zeros) is a singular stretched-up arm
            task_frame="link_eef",
            description="UFactory xArm 7, 7-R arm",
        ),
        _entry(
            "z1",
            "Z1Loader",
            locked_joints=("jointGripper",),
            reference="arm_up",
            task_frame="gripperStator",
            description="Unitree Z1, 6-R arm, gripper locked",
            # its SRDF disables nothing, and these collision cylinders overlap across the compact joints 2 and 5
            disabled_pairs=(("link00", "link02"), ("link04", "link06")),
        ),
        _entry(
            "talos_arm",
            "TalosArmLoader",
            locked_joints=("gripper_left_joint",),
            q0=_TALOS_ARM_READY,
            task_frame="gripper_left_base_link",
            description="PAL TALOS left arm, 6-R (its first joint is fixed in this URDF), gripper locked",
        ),
        _entry(
            "ur5",
            "UR5Loader",
            q0=_UR_HOME,
            task_frame="tool0",
            description="Universal Robots UR5, 6-R arm",
        ),
        _entry(
            "ur10",
            "UR10Loader",
            srdf="ur_description/srdf/ur5.srdf",  # the loader has none; the UR5's links and disabled pairs are the same
            q0=_UR_HOME,
            task_frame="tool0",
            description="Universal Robots UR10, 6-R arm (disabled pairs from the UR5's SRDF)",
        ),
    )
}


def example_robot_names() -> list[str]:
    """Names of the registered robots whose files the installed example-robot-data ships, sorted."""
    names = []
    for name, entry in EXAMPLE_ROBOTS.items():
        try:
            entry.robots_dir()
        except RobotModelError:
            continue
        names.append(name)
    return sorted(names)


def get_example_robot(name: str, field: str = "robot.model") -> ExampleRobot:
    """Registry entry of ``name``; raises :class:`ConfigError` listing the robots available."""
    if not isinstance(name, str) or name not in EXAMPLE_ROBOTS:
        raise ConfigError(field, f"unknown robot {name!r}; allowed: {', '.join(example_robot_names())}")
    return EXAMPLE_ROBOTS[name]


def load_example_robot(
    name: str,
    *,
    locked_joints: tuple[str, ...] | list[str] | None = None,
    collision: str = "convex",
    gravity: np.ndarray | list[float] | None = None,
    capsules: bool = True,
    lock_reference: str | None = None,
    q_lock: np.ndarray | list[float] | None = None,
) -> Robot:
    """Load an example-robot-data arm offline, with its SRDF.

    Args:
        name: a name of :func:`example_robot_names`.
        locked_joints: joints to hold fixed; None means the entry's default (e.g. the Panda's fingers). They are
            held at the entry's reference configuration (or its ``q0``).
        collision: collision-mesh representation, one of :data:`~pinavoid.model.robot.COLLISION_MODELS`.
        gravity: gravity [m/s^2], shape (3,); None keeps Pinocchio's (0, 0, -9.81).
        capsules: turn URDF collision cylinders into capsules.
        lock_reference: SRDF configuration to hold the locked joints at (default: the entry's reference).
        q_lock: a full-model configuration to hold them at instead, shape (nq,).

    Raises:
        ConfigError: unknown robot, unknown locked joint or collision model.
    """
    entry = get_example_robot(name)
    robots = entry.robots_dir()
    share = robots.parent.parent  # package://example-robot-data/robots/... resolves from here
    has_reference = entry.srdf is not None and entry.reference is not None
    robot = Robot(
        robots / entry.urdf,
        gravity=gravity,
        capsules=capsules,
        package_dirs=[str(share)],
        srdf=robots / entry.srdf if entry.srdf is not None else None,
        locked_joints=entry.locked_joints if locked_joints is None else tuple(locked_joints),
        lock_reference=lock_reference if lock_reference is not None else (entry.reference if has_reference else None),
        q_lock=q_lock if q_lock is not None else (None if has_reference or lock_reference else dict(entry.q0)),
        collision=collision,
    )
    robot.disabled_pairs |= {frozenset(pair) for pair in entry.disabled_pairs}
    return robot
