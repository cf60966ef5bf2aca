"""A second plant: the same robot and scene stepped by MuJoCo (``[sim] engine = "mujoco"``, the optional extra
``pip install 'pinavoid[mujoco]'``), a trusted engine to check pinavoid's own contact results against.

The MuJoCo model is generated from the Pinocchio model (MJCF, :func:`scene_mjcf`), so the rigid-body dynamics are
the same: one body per joint with Pinocchio's inertia (mass, centre of mass, full inertia tensor about it), a hinge
or slide joint along the joint's axis, no joint limits, Pinocchio's armature and gravity, and joint damping B_v:
pinavoid's viscous friction, evaluated explicitly at every integrator stage as :class:`~pinavoid.sim.Plant` does.
``rk4`` is MuJoCo's RK4 and ``semi-implicit-euler`` its Euler integrator with ``eulerdamp`` off (the damping
explicit), at the time step dt / substeps; τ is applied through ``qfrc_applied``, held over the control period.
Without contact the two plants agree per step to rounding: 5e-14 on the 10-R arm, 1.4e-14 on the Panda
(tests/test_mujoco.py; ABA and MuJoCo's CRB + LDL differ in q̈ as ABA and CRBA do within Pinocchio).

The world: the robot's collision geometries become geoms of their bodies (capsules, cylinders, boxes, spheres,
ellipsoids; convex hulls and meshes as mesh geoms of their vertices, whose convex hull MuJoCo collides), the
obstacles geoms of the world (a half-space a plane with its normal and offset), the moving ones mocap bodies set to
their pose at the start of every substep (held over the substep, where pinavoid's contact moves them at every
stage). A mocap body has no velocity in MuJoCo's contact (its damping sees the link's speed alone; pinavoid's uses
the relative speed), so against a moving obstacle the two engines differ by the damping of its approach. Point
clouds (``shape = "points"``) are refused: one contact pair per point and link.

Contact (``sim.contact = "compliant"``): MuJoCo resolves it (soft constraints, Newton solver, elliptic friction cones)
on exactly pinavoid's pairs (explicit ``<pair>`` elements: link–obstacle and the self-collision pairs; every geom
has ``contype = conaffinity = 0``). MuJoCo's contact is a spring-damper in acceleration space,
a₁ + d (b ṙ + k r) = (1 − d) a₀, mass-normalised: there is no force stiffness to copy. It is set
(``solref = (−k, −b)``, :func:`mujoco_solref`) to match pinavoid's Hunt–Crossley contact in a reference impact, a
body of m₀ = 1 kg arriving at v₀ = 1 m/s: the same peak depth and the same restitution,

    δ₀ = ((e + 1) m₀ v₀² / (2 k_HC))^(1/(e+1))                    Hunt–Crossley's peak depth (undamped)
    r₀ = max(1 − 2 c v₀ / 3, 0),  ζ = −ln r₀ / √(π² + ln² r₀)      its restitution, as a damping ratio
    ω = v₀ φ(ζ) / δ₀,  φ(ζ) = exp(−ζ/√(1 − ζ²) · atan(√(1 − ζ²)/ζ))   (φ(1) = e⁻¹): the same peak depth
    k = ω²,  b = 2 ζ ω

At pinavoid's defaults (k_HC = 1e7 N/m^1.5, e = 1.5, c = 0.5 s/m): δ₀ = 1.73 mm, r₀ = 2/3, ζ = 0.128,
ω = 479 rad/s (k = 2.29e5 1/s², b = 123 1/s). A heavier body sinks deeper into Hunt–Crossley's contact (δ ∝
m^0.4), not into MuJoCo's. ``solimp`` is MuJoCo's default; the friction is Coulomb's μ (``condim = 3``; 1 when
μ = 0). Measured (tests/test_mujoco.py): paper-fig2 without avoidance stops 2.58 mm into the obstacles with a peak
pair force of 1.47 kN (pinavoid's contact: 2.75 mm, 1.67 kN). A link resting on a box by two contacts keeps
ringing at ~1e-3 rad/s with 2 or 4 substeps (MuJoCo's stick–slip at ζ = 0.13, μ = 0.3; it settles with 1, 3 or 8
substeps, or from c = 1 s/m).

The log: :attr:`~MujocoPlant.normal_forces` sums ``mj_contactForce``'s normal component over the contacts of each
pair (MuJoCo may give a pair several), and :attr:`~MujocoPlant.penetration` is the largest −dist, both at the start
of the step, as the pinocchio plant logs them. Disturbances act through ``xfrc_applied`` on the frame's body: the
force at the frame's origin, set at the start of every substep (so, as the obstacles, held over the substep).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import Any

import coal
import mujoco
import numpy as np
import pinocchio as pin

from ..distance import Halfspace, Obstacle, Points
from ..errors import ConfigError, RobotModelError
from ..model import Robot
from ..model.geometry import mesh_vertices
from .contact import ContactParameters, PlantWorld
from .plant import Plant

#: the reference impact MuJoCo's contact is matched to: mass m₀ [kg] and speed v₀ [m/s]
REFERENCE_MASS, REFERENCE_SPEED = 1.0, 1.0
#: torsional and rolling friction of the explicit pairs (unused with condim 3) [m]
_SPIN_ROLL = (0.005, 0.0001, 0.0001)
_ROBOT_RGBA, _OBSTACLE_RGBA = "0.55 0.6 0.7 1", "0.85 0.25 0.2 0.6"
#: Pinocchio's 1-DoF joints: short name -> (MuJoCo type, axis); None: the joint's own ``axis``
_JOINTS: dict[str, tuple[str, tuple[float, float, float] | None]] = {
    "JointModelRX": ("hinge", (1.0, 0.0, 0.0)),
    "JointModelRY": ("hinge", (0.0, 1.0, 0.0)),
    "JointModelRZ": ("hinge", (0.0, 0.0, 1.0)),
    "JointModelRevoluteUnaligned": ("hinge", None),
    "JointModelPX": ("slide", (1.0, 0.0, 0.0)),
    "JointModelPY": ("slide", (0.0, 1.0, 0.0)),
    "JointModelPZ": ("slide", (0.0, 0.0, 1.0)),
    "JointModelPrismaticUnaligned": ("slide", None),
}


def mujoco_solref(contact: ContactParameters) -> tuple[float, float]:
    """MuJoCo's ``solref = (−k [1/s²], −b [1/s])`` matching the Hunt–Crossley ``contact`` in the reference impact
    (m₀ = 1 kg at v₀ = 1 m/s: the same peak depth and restitution; the module's docstring gives the formulas)."""
    e, m0, v0 = contact.exponent, REFERENCE_MASS, REFERENCE_SPEED
    depth = ((e + 1.0) * m0 * v0**2 / (2.0 * contact.stiffness)) ** (1.0 / (e + 1.0))  # δ₀ [m]
    restitution = max(1.0 - 2.0 * contact.damping * v0 / 3.0, 0.0)
    if restitution <= 0.0:
        zeta = 1.0
    else:
        log_r = math.log(restitution)
        zeta = -log_r / math.sqrt(math.pi**2 + log_r**2)
    s = math.sqrt(max(1.0 - zeta**2, 0.0))
    if s < 1e-9:
        peak = math.exp(-1.0)
    elif zeta < 1e-12:
        peak = 1.0
    else:
        peak = math.exp(-zeta / s * math.atan(s / zeta))  # φ(ζ): x_max = v φ(ζ) / ω
    omega = v0 * peak / depth
    return -(omega**2), -max(2.0 * zeta * omega, 1e-9 * omega)  # b > 0: MuJoCo's direct form wants both negative


def _num(values: Any) -> str:
    """Floats as MJCF text, each with the shortest representation that reads back exactly."""
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _quat(rotation: np.ndarray) -> np.ndarray:
    """MuJoCo's quaternion (w, x, y, z) of a rotation matrix, shape (4,)."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, dtype=float).ravel())
    return quat


def _pose(element: ET.Element, placement: pin.SE3) -> None:
    """Set ``pos`` and ``quat`` of an MJCF element (skipped when zero or identity, so they stay exact)."""
    if np.any(placement.translation != 0.0):
        element.set("pos", _num(placement.translation))
    if np.any(placement.rotation != np.eye(3)):
        element.set("quat", _num(_quat(placement.rotation)))


def _shape(element: ET.Element, geometry: coal.CollisionGeometry, name: str, assets: ET.Element, field: str) -> None:
    """Type and size of an MJCF geom for a coal shape (meshes become ``<mesh>`` assets of their vertices)."""
    if isinstance(geometry, coal.Capsule):
        element.set("type", "capsule")
        element.set("size", _num([geometry.radius, geometry.halfLength]))
    elif isinstance(geometry, coal.Cylinder):
        element.set("type", "cylinder")
        element.set("size", _num([geometry.radius, geometry.halfLength]))
    elif isinstance(geometry, coal.Box):
        element.set("type", "box")
        element.set("size", _num(geometry.halfSide))
    elif isinstance(geometry, coal.Sphere):
        element.set("type", "sphere")
        element.set("size", _num([geometry.radius]))
    elif isinstance(geometry, coal.Ellipsoid):
        element.set("type", "ellipsoid")
        element.set("size", _num(geometry.radii))
    elif isinstance(geometry, (coal.ConvexBase, coal.BVHModelBase)):
        mesh = f"{name}_mesh"
        ET.SubElement(assets, "mesh", name=mesh, vertex=_num(mesh_vertices(geometry)))
        element.set("type", "mesh")
        element.set("mesh", mesh)
    else:
        raise ConfigError(field, f"{name}: MuJoCo has no counterpart of the coal shape {type(geometry).__name__} "
                          "(supported: capsule, cylinder, box, sphere, ellipsoid, convex hull, mesh)")  # fmt: skip


def _obstacle_geom(parent: ET.Element, obstacle: Obstacle, placement: pin.SE3, assets: ET.Element) -> ET.Element:
    """An obstacle's geom in ``parent`` at ``placement`` (of the shape's frame in the parent's)."""
    geom = ET.SubElement(parent, "geom", name=obstacle.name, rgba=_OBSTACLE_RGBA)
    if isinstance(obstacle, Halfspace):  # the plane n·x = offset, its z axis the outward normal n
        n = obstacle.unit_normal
        x = np.cross([0.0, 0.0, 1.0], n) if abs(n[2]) < 0.9 else np.cross([1.0, 0.0, 0.0], n)
        x /= np.linalg.norm(x)
        plane = pin.SE3(np.column_stack([x, np.cross(n, x), n]), n * float(obstacle.offset))
        geom.set("type", "plane")
        geom.set("size", "0 0 1")  # infinite
        _pose(geom, placement * plane)
        return geom
    _shape(geom, obstacle.geometry(), obstacle.name, assets, f"obstacle {obstacle.name}.shape")
    _pose(geom, placement)
    return geom


def scene_mjcf(
    robot: Robot,
    friction: np.ndarray,
    obstacles: Sequence[Obstacle] = (),
    pairs: Sequence[tuple[str, str]] = (),
    contact: ContactParameters | None = None,
    sites: Sequence[int] = (),
    integrator: str = "rk4",
    timestep: float = 1e-3,
) -> str:
    """The MJCF text of ``robot`` among ``obstacles`` (the module's docstring says how each part is mapped).

    Args:
        robot: the robot (its Pinocchio model and collision geometry).
        friction: viscous joint friction B_v [N m s/rad], shape (nv,): the joints' damping.
        obstacles: the obstacles; moving ones (with a ``motion``) become mocap bodies named after them.
        pairs: (link geometry, obstacle or link geometry) names of the pairs that may touch.
        contact: the contact parameters of ``pairs``; None: no contact (``pairs`` ignored).
        sites: Pinocchio frame ids that get a site (named after the frame) on their joint's body.
        integrator: ``rk4`` or ``semi-implicit-euler``.
        timestep: MuJoCo's time step [s].

    Raises:
        ConfigError: a name shared by a robot geometry or body and an obstacle, or a shape MuJoCo lacks.
        RobotModelError: a joint that is not 1-DoF revolute or prismatic.
    """
    model = robot.model
    root = ET.Element("mujoco", model=robot.name)
    ET.SubElement(root, "compiler", angle="radian", inertiafromgeom="false")
    option = ET.SubElement(root, "option", timestep=repr(float(timestep)), gravity=_num(model.gravity.linear),
                           integrator="RK4" if integrator == "rk4" else "Euler", cone="elliptic")  # fmt: skip
    flags = {"eulerdamp": "disable"}
    if contact is None or not pairs:
        flags["contact"] = "disable"
    ET.SubElement(option, "flag", flags)
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", contype="0", conaffinity="0", rgba=_ROBOT_RGBA)
    assets = ET.SubElement(root, "asset")
    world = ET.SubElement(root, "worldbody")
    bodies: dict[int, ET.Element] = {0: world}
    body_names = {}
    for j in range(1, model.njoints):
        joint = model.joints[j]
        kind = _JOINTS.get(joint.shortname())
        if kind is None or joint.nq != 1 or joint.nv != 1:
            raise RobotModelError(f"robot.urdf: joint {model.names[j]!r} ({joint.shortname()}) has no MuJoCo "
                                  "counterpart here (1-DoF revolute or prismatic only)")  # fmt: skip
        link = next((f.name for f in model.frames if f.type == pin.BODY and f.parentJoint == j), model.names[j])
        body_names[j] = str(link)
        body = ET.SubElement(bodies[int(model.parents[j])], "body", name=str(link))
        _pose(body, model.jointPlacements[j])
        inertia = model.inertias[j]
        I = inertia.inertia
        ET.SubElement(body, "inertial", pos=_num(inertia.lever), mass=repr(float(inertia.mass)),
                      fullinertia=_num([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]))  # fmt: skip
        axis = kind[1] if kind[1] is not None else np.asarray(joint.axis, dtype=float)
        k = joint.idx_v
        ET.SubElement(body, "joint", name=str(model.names[j]), type=kind[0], axis=_num(axis),
                      damping=repr(float(friction[k])), armature=repr(float(model.armature[k])))  # fmt: skip
        bodies[j] = body
    for go in robot.collision_model.geometryObjects:
        geom = ET.SubElement(bodies[int(go.parentJoint)], "geom", name=go.name)
        _shape(geom, go.geometry, go.name, assets, "robot.collision")
        _pose(geom, go.placement)
    for frame_id in sites:
        frame = model.frames[frame_id]
        site = ET.SubElement(bodies[int(frame.parentJoint)], "site", name=f"{frame.name}_site")
        _pose(site, frame.placement)
    taken = {go.name for go in robot.collision_model.geometryObjects} | set(body_names.values())
    for i, obstacle in enumerate(obstacles):
        if obstacle.name in taken:
            raise ConfigError(f"obstacles[{i}].name", f"{obstacle.name!r} is also a link or a link geometry of "
                              f"{robot.name}: MuJoCo needs distinct names")  # fmt: skip
        if isinstance(obstacle, Points):  # one contact pair per point and link: not what MuJoCo is for here
            raise ConfigError(f"obstacles[{i}].shape", f"{obstacle.name}: sim.engine = 'mujoco' takes no point "
                              "cloud ('points'); allowed with MuJoCo: sphere, box, cylinder, capsule, mesh, "
                              "halfspace (or use sim.engine = 'pinocchio')")  # fmt: skip
        if obstacle.motion is None:
            _obstacle_geom(world, obstacle, obstacle.placement(), assets)
        else:
            body = ET.SubElement(world, "body", name=obstacle.name, mocap="true")
            _pose(body, obstacle.placement())
            _obstacle_geom(body, obstacle, pin.SE3.Identity(), assets)
    if contact is not None and pairs:
        section = ET.SubElement(root, "contact")
        k, b = mujoco_solref(contact)
        mu = float(contact.friction)
        for first, second in pairs:
            ET.SubElement(section, "pair", geom1=first, geom2=second, condim="3" if mu > 0.0 else "1",
                          friction=_num([mu, mu, *_SPIN_ROLL]), solref=_num([k, b]))  # fmt: skip
    if not len(assets):
        root.remove(assets)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


class MujocoPlant(Plant):
    """The plant of :class:`~pinavoid.sim.Plant` (same constructor, :meth:`step`, log and energy) stepped by MuJoCo.

    Each :meth:`step` sets MuJoCo's whole state from its arguments (positions, velocities, time, a cold solver
    start), so, as the pinocchio plant, it is a function of (q, q̇, τ, dt, t) alone.

    Args:
        robot: the robot (its model's gravity is the plant's).
        friction: viscous friction B_v [N m s/rad], scalar or one per joint (MuJoCo's joint damping).
        integrator: ``rk4`` (MuJoCo's RK4) or ``semi-implicit-euler`` (MuJoCo's Euler, damping explicit).
        substeps: MuJoCo steps per control period [-].
        effort_limit: τ_max [N m] per joint, shape (nv,), or None for no saturation.
        world: the obstacles and contact parameters of the pairs, and the disturbances
            (:class:`~pinavoid.sim.contact.PlantWorld`); None: the robot alone.
        dt: control period [s]; MuJoCo's time step is dt / substeps (a :meth:`step` with another dt sets it).
        obstacles: obstacles to place in the model when ``world`` brings none (contact off: geoms nothing touches,
            the moving ones mocap bodies that move, for a viewer or a loop of one's own).

    Attributes:
        mj_model: the ``mujoco.MjModel``; :attr:`xml` its MJCF text.
        mj_data: the ``mujoco.MjData`` the steps run in.
        pairs: (first, second) geometry names of the C pairs of :attr:`normal_forces`.
    """

    external = True

    def __init__(
        self, robot: Robot, friction: float | np.ndarray = 0.0, integrator: str = "rk4", substeps: int = 1,
        effort_limit: np.ndarray | None = None, world: PlantWorld | None = None, *, dt: float,
        obstacles: Sequence[Obstacle] = (),
    ) -> None:  # fmt: skip
        super().__init__(robot, friction, integrator, substeps, effort_limit, world)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ConfigError("control.dt", f"must be a finite time step > 0 [s], got {dt!r}")
        if self.substeps < 1:
            raise ConfigError("sim.substeps", f"must be at least 1, got {substeps!r}")
        self.robot = robot
        distances = None if world is None else world.distances
        contact = None if world is None else world.contact
        self.obstacles: tuple[Obstacle, ...] = tuple(distances.obstacles if distances is not None else obstacles)
        self.pairs: tuple[tuple[str, str], ...] = distances.pairs if distances is not None else ()
        pushes = () if world is None else world.disturbances
        frames = sorted({push.frame_id for push in pushes if robot.model.frames[push.frame_id].parentJoint != 0})
        self.xml = scene_mjcf(robot, self.friction, self.obstacles, self.pairs, contact, frames, integrator,
                              dt / self.substeps)  # fmt: skip
        try:
            self.mj_model = mujoco.MjModel.from_xml_string(self.xml)
        except ValueError as exc:
            raise RobotModelError(f"robot.urdf: MuJoCo cannot compile {robot.name}: {exc}") from None
        self.mj_data = mujoco.MjData(self.mj_model)
        m = self.mj_model
        joints = robot.model.joints
        # MuJoCo's address of each of Pinocchio's coordinates
        order = sorted(range(1, robot.model.njoints), key=lambda j: joints[j].idx_v)
        self._qpos = np.array([m.joint(str(robot.model.names[j])).qposadr[0] for j in order])
        self._dof = np.array([m.joint(str(robot.model.names[j])).dofadr[0] for j in order])
        self._integrate = self._rk4 if integrator == "rk4" else mujoco.mj_Euler
        self._moving = [(o, int(m.body(o.name).mocapid[0])) for o in self.obstacles if o.motion is not None]
        self._pushes = [(push, int(m.site_bodyid[m.site(f"{robot.model.frames[push.frame_id].name}_site").id]),
                         int(m.site(f"{robot.model.frames[push.frame_id].name}_site").id),
                         np.asarray(push.force, dtype=float), np.asarray(push.torque, dtype=float))
                        for push in pushes if push.frame_id in frames]  # fmt: skip
        self._pair_of: dict[tuple[int, int], int] = {}
        for k, (first, second) in enumerate(self.pairs if contact is not None else ()):
            a, b = m.geom(first).id, m.geom(second).id
            self._pair_of[(a, b)] = self._pair_of[(b, a)] = k
        self._log = bool(self._pair_of)
        self._wrench = np.zeros(6)

    @classmethod
    def from_simulation(cls, simulation: Any) -> MujocoPlant:
        """The MuJoCo plant of a built :class:`~pinavoid.sim.Simulation` (its robot, friction, integrator, limits,
        contact, disturbances and obstacles; the obstacles are placed even without contact)."""
        plant, distances = simulation.plant, simulation.distances
        return cls(distances.robot, plant.friction, plant.integrator, plant.substeps, plant.effort_limit,
                   plant.world, dt=simulation.dt, obstacles=distances.obstacles)  # fmt: skip

    @classmethod
    def from_scenario(cls, scenario: Any, strategy: str | None = None) -> MujocoPlant:
        """The MuJoCo plant of a :class:`~pinavoid.scenarios.Scenario` (whatever its ``sim.engine``):
        ``scenario.mujoco_plant(strategy)`` (:func:`pinavoid.scenarios.build_mujoco_plant`; the scenarios import this
        layer, not the other way round)."""
        return scenario.mujoco_plant(strategy)

    def _rk4(self, m: Any, d: Any) -> None:
        mujoco.mj_RungeKutta(m, d, 4)

    def _set_state(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, t: float) -> None:
        d = self.mj_data
        d.time = t
        d.qpos[self._qpos] = q
        d.qvel[self._dof] = dq
        d.qacc_warmstart[:] = 0.0
        d.qfrc_applied[self._dof] = tau

    def _place_world(self, t: float) -> None:
        """Moving obstacles at their pose at ``t`` [s] and the pushes active then (needs the kinematics)."""
        m, d = self.mj_model, self.mj_data
        for obstacle, mocap in self._moving:
            state = obstacle.state(t)
            d.mocap_pos[mocap] = state.position
            d.mocap_quat[mocap] = _quat(state.rotation)
        if self._pushes:
            mujoco.mj_kinematics(m, d)
            d.xfrc_applied[:] = 0.0
            for push, body, site, force, torque in self._pushes:
                if push.start <= t < push.stop:  # F at the frame's origin = F at the COM and (p − c) × F
                    d.xfrc_applied[body, :3] += force
                    d.xfrc_applied[body, 3:] += torque + np.cross(d.site_xpos[site] - d.xipos[body], force)

    def _read_contacts(self) -> None:
        """:attr:`normal_forces` [N] and :attr:`penetration` [m] from MuJoCo's contacts of the last forward pass."""
        m, d = self.mj_model, self.mj_data
        forces = np.zeros(len(self.pairs))
        depth = 0.0
        contacts = d.contact
        for i in range(d.ncon):
            if contacts.efc_address[i] < 0:
                continue
            k = self._pair_of.get((int(contacts.geom[i, 0]), int(contacts.geom[i, 1])))
            if k is None:
                continue
            mujoco.mj_contactForce(m, d, i, self._wrench)
            forces[k] += self._wrench[0]
            depth = max(depth, -float(contacts.dist[i]))
        self.normal_forces, self.penetration = forces, depth

    def forward(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, t: float = 0.0) -> np.ndarray:
        """MuJoCo's q̈ [rad/s²] at (q, q̇, t) under ``tau`` [N m] (as given, not saturated), shape (nv,): contact and
        pushes included; updates :attr:`normal_forces` and :attr:`penetration`, and leaves ``mj_data`` holding the
        forward pass (``qfrc_constraint``: the contact's joint torques)."""
        self._set_state(np.asarray(q, dtype=float), np.asarray(dq, dtype=float), np.asarray(tau, dtype=float), t)
        self._place_world(t)
        mujoco.mj_forward(self.mj_model, self.mj_data)
        if self._log:
            self._read_contacts()
        return self.mj_data.qacc[self._dof].copy()

    def acceleration(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations q̈ [rad/s²] under torque ``tau`` [N m] at t = 0 (:meth:`forward`)."""
        return self.forward(q, dq, tau, 0.0)

    def contact_torque(self, q: np.ndarray, dq: np.ndarray, t: float = 0.0) -> np.ndarray:
        """The contacts' joint torques τ_c [N m] at (q, q̇, t) (MuJoCo's ``qfrc_constraint``; no joint limits or
        other constraints here), shape (nv,); updates :attr:`normal_forces` and :attr:`penetration`."""
        self.forward(q, dq, np.zeros(self.robot.nv), t)
        return self.mj_data.qfrc_constraint[self._dof].copy()

    def step(
        self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, dt: float, t: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """State after ``dt`` [s] from time ``t`` [s] with the commanded ``tau`` [N m] held constant (saturated by
        :meth:`applied`), in ``substeps`` MuJoCo steps; logs the contact at the start of the step."""
        m, d = self.mj_model, self.mj_data
        h = dt / self.substeps
        if m.opt.timestep != h:
            m.opt.timestep = h
        self._set_state(q, dq, self.applied(np.asarray(tau, dtype=float)), t)
        integrate = self._integrate
        for i in range(self.substeps):
            self._place_world(t + i * h)
            mujoco.mj_forward(m, d)
            if i == 0 and self._log:
                self._read_contacts()
            integrate(m, d)
        return d.qpos[self._qpos].copy(), d.qvel[self._dof].copy()
