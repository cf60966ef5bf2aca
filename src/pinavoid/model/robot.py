"""A robot: Pinocchio's kinematic/dynamic model and collision geometry, loaded from a URDF (and an SRDF)."""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from xml.etree import ElementTree

import coal
import numpy as np
import pinocchio as pin

from ..errors import ConfigError, FrameNotFound, RobotModelError
from .geometry import bounding_capsule, convex_hull, fit_capsule, mesh_vertices
from .planar import planar_urdf

#: How a robot's collision meshes are represented: ``"convex"`` their convex hulls (exact signed distance, also
#: when penetrating), ``"capsules"`` a bounding capsule each (fastest), ``"mesh"`` the BVH meshes as loaded (no
#: penetration depth: overlapping meshes read distance 0).
COLLISION_MODELS = ("convex", "capsules", "mesh")

_PLANAR = re.compile(r"^planar([1-9][0-9]*)$")


def urdf_dir() -> Path:
    """Folder of the URDFs shipped with pinavoid (``urdf/`` of the source tree, or its copy in the wheel)."""
    packaged = Path(__file__).resolve().parent.parent / "_urdf"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[3] / "urdf"


def shipped_urdfs() -> list[str]:
    """Names of the shipped URDFs (usable as ``robot.urdf`` in a scenario)."""
    return sorted(p.stem for p in urdf_dir().glob("*.urdf"))


def resolve_urdf(name_or_path: str, base_dir: Path | None = None, field: str = "robot.urdf") -> Path:
    """Return the URDF file meant by ``name_or_path``.

    Resolution order: a shipped URDF by name (``"planar10"``); a ``planarN`` name, generated on demand with
    :func:`~pinavoid.model.planar_urdf`; a path, relative to ``base_dir`` (the scenario file's folder) when not
    absolute.
    """
    shipped = urdf_dir() / f"{name_or_path}.urdf"
    if "/" not in name_or_path and shipped.is_file():
        return shipped
    match = _PLANAR.match(name_or_path)
    if match:
        path = Path(tempfile.gettempdir()) / "pinavoid-urdf" / f"{name_or_path}.urdf"
        text = planar_urdf(int(match.group(1)))
        if not path.is_file() or path.read_text() != text:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(suffix=".tmp", dir=path.parent)
            with os.fdopen(fd, "w") as f:
                f.write(text)
            os.replace(tmp, path)
        return path
    path = Path(name_or_path).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    if not path.is_file():
        raise ConfigError(
            field,
            f"URDF {name_or_path!r} not found (looked for {path}); shipped URDFs: {', '.join(shipped_urdfs())}, "
            "or planarN for a generated N-R planar arm, or a path relative to the scenario file",
        )
    return path


class Robot:
    """Kinematic/dynamic model (Pinocchio ``Model``) and collision ``GeometryModel`` of a URDF robot.

    Loading steps: parse the URDF (meshes resolved against the URDF's folder, then ``package_dirs``); read the
    SRDF's reference configurations and disabled collision pairs; lock ``locked_joints`` with
    ``pin.buildReducedModel`` (model, collision and visual geometry alike); turn URDF cylinders into capsules
    (``capsules``); replace collision meshes according to ``collision``.

    Attributes:
        urdf_path: the URDF file loaded.
        srdf_path: the SRDF file read, or None.
        name: the robot's name (the URDF ``<robot name>``).
        model: Pinocchio model (reduced if joints are locked); its ``gravity`` is set from the ``gravity`` argument.
        collision_model: collision geometry of the links (URDF cylinders turned into capsules if ``capsules``,
            meshes replaced according to ``collision``).
        visual_model: visual geometry (meshes as in the URDF).
        collision: how collision meshes are represented, one of :data:`COLLISION_MODELS`.
        locked_joints: names of the joints held fixed, in the order given.
        q_lock: configuration of the full (unreduced) model the locked joints are held at, shape (nq_full,).
        nv: number of velocity coordinates (joints) [-].
        joint_names: name of the joint of each velocity coordinate, nv entries.
        lower, upper: joint position limits [rad] (revolute) or [m] (prismatic), shape (nv,).
        velocity_limit: joint velocity limits [rad/s] or [m/s], shape (nv,).
        effort_limit: joint effort limits [N m] or [N], shape (nv,).
        reference_configurations: the SRDF's ``<group_state>`` configurations of the (reduced) model by name,
            each of shape (nv,) (joints the SRDF does not mention keep their neutral value).
        disabled_pairs: link-name pairs whose collisions the SRDF disables.
    """

    def __init__(
        self,
        urdf: str | Path,
        *,
        gravity: np.ndarray | list[float] | None = None,
        capsules: bool = True,
        package_dirs: list[str] | None = None,
        field: str = "robot.urdf",
        srdf: str | Path | None = None,
        locked_joints: Sequence[str] = (),
        q_lock: np.ndarray | Sequence[float] | Mapping[str, float] | None = None,
        lock_reference: str | None = None,
        collision: str = "convex",
    ) -> None:
        """Load the robot.

        Args:
            urdf: the URDF file.
            gravity: gravity vector [m/s^2], shape (3,); None keeps Pinocchio's (0, 0, -9.81).
            capsules: turn URDF collision cylinders into capsules of the same radius and length.
            package_dirs: folders ``package://`` mesh URIs are resolved against (after the URDF's own folder).
            field: dotted scenario field named in URDF errors.
            srdf: SRDF file: reference configurations (``<group_state>``) and disabled collision pairs.
            locked_joints: joints held fixed (removed from the model) at their value in the lock configuration.
            q_lock: the lock configuration: a full-model configuration [rad or m], shape (nq,), or joint positions
                by name applied over the ``lock_reference`` configuration (or over the neutral one).
            lock_reference: SRDF reference configuration to lock joints at when ``q_lock`` is not an array;
                default: Pinocchio's neutral configuration.
            collision: collision-mesh representation, one of :data:`COLLISION_MODELS`.

        Raises:
            RobotModelError: a file is missing or unparsable, or a joint left movable is not 1-DoF.
            ConfigError: unknown ``collision``, locked joint, reference name, or a lock value outside its limits.
        """
        if collision not in COLLISION_MODELS:
            raise ConfigError(
                "robot.collision",
                f"unknown collision model {collision!r}; allowed: {', '.join(COLLISION_MODELS)} (convex: convex hull "
                "of each mesh, capsules: bounding capsule of each mesh, mesh: the meshes as loaded)",
            )
        path = Path(urdf)
        if not path.is_file():
            raise RobotModelError(f"{field}: URDF file {str(path)!r} does not exist")
        try:
            # the URDF's own folder first, so meshes given relative to it load
            dirs = [str(path.resolve().parent), *(package_dirs or [])]
            model, collision_model, visual_model = pin.buildModelsFromUrdf(str(path), dirs)
        except Exception as exc:  # Pinocchio raises ValueError/RuntimeError with multi-line text
            raise RobotModelError(f"{field}: cannot parse URDF {str(path)!r}: {_first_line(exc)}") from None
        self.urdf_path = path
        self.srdf_path: Path | None = None
        self.disabled_pairs: set[frozenset[str]] = set()
        if srdf is not None:
            self.srdf_path = Path(srdf)
            self.disabled_pairs = _read_srdf(model, self.srdf_path)
        self.collision = collision
        #: the joint of each configuration coordinate of the full (unreduced) model, one per coordinate
        self.full_joint_names = [
            str(model.names[j]) for j in range(1, model.njoints) for _ in range(model.joints[j].nq)
        ]
        self.locked_joints, self.q_lock = _locking(model, locked_joints, q_lock, lock_reference)
        if self.locked_joints:
            ids = [model.getJointId(name) for name in self.locked_joints]
            model, (collision_model, visual_model) = pin.buildReducedModel(
                model, [collision_model, visual_model], ids, self.q_lock
            )
        multi = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nv != 1 or model.joints[j].nq != 1]
        if multi:
            raise RobotModelError(
                f"{field}: {path.name} has joints that are not 1-DoF revolute/prismatic ({', '.join(multi)}: "
                "continuous, floating or planar); only revolute and prismatic joints are supported (others can be "
                "held fixed with robot.locked_joints)"
            )
        if model.nv == 0:
            raise RobotModelError(f"{field}: {path.name} has no movable joint")
        self.model = model
        self.collision_model = collision_model
        self.visual_model = visual_model
        if gravity is not None:
            self.model.gravity.linear = np.asarray(gravity, dtype=float)
        if capsules:
            self._cylinders_to_capsules()
        if collision != "mesh":
            self._replace_meshes(collision)
        self.name = str(model.name)
        self.joint_names = [""] * model.nv
        for j in range(1, model.njoints):
            joint = model.joints[j]
            for k in range(joint.idx_v, joint.idx_v + joint.nv):
                self.joint_names[k] = str(model.names[j])
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        self.velocity_limit = np.array(model.velocityLimit, dtype=float)
        self.effort_limit = np.array(model.effortLimit, dtype=float)
        self._prismatic = np.zeros(model.nv, dtype=bool)
        for j in range(1, model.njoints):
            joint = model.joints[j]
            if "P" in joint.shortname().removeprefix("JointModel"):  # JointModelPX/PY/PZ/PrismaticUnaligned
                self._prismatic[joint.idx_v : joint.idx_v + joint.nv] = True
        self.reference_configurations: dict[str, np.ndarray] = {
            str(entry.key()): np.array(entry.data(), dtype=float) for entry in model.referenceConfigurations
        }

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    @property
    def frame_names(self) -> list[str]:
        return [f.name for f in self.model.frames]

    def frame_id(self, name: str, field: str = "robot.task_frame") -> int:
        """Index of frame ``name``; raises :class:`FrameNotFound` listing the frames that exist.

        When several frames share the name (a URDF fixed joint named like its child link, as in the Z1's
        ``gripperStator``), the link's BODY frame is chosen; the two coincide.
        """
        if not isinstance(name, str) or not self.model.existFrame(name):
            raise FrameNotFound(str(name), self.frame_names, field)
        matches = [i for i, frame in enumerate(self.model.frames) if frame.name == name]
        order = (pin.BODY, pin.OP_FRAME, pin.FIXED_JOINT, pin.JOINT, pin.SENSOR)
        types = [self.model.frames[i].type for i in matches]
        ranks = [order.index(t) if t in order else len(order) for t in types]
        return int(matches[ranks.index(min(ranks))])

    def support_mask(self, joint_id: int) -> np.ndarray:
        """Boolean mask of shape (nv,): the velocity coordinates that move joint ``joint_id``'s body."""
        mask = np.zeros(self.model.nv, dtype=bool)
        for j in self.model.supports[joint_id]:
            if j == 0:
                continue
            jm = self.model.joints[j]
            mask[jm.idx_v : jm.idx_v + jm.nv] = True
        return mask

    def reduce_configuration(self, q_full: np.ndarray | Sequence[float], field: str = "robot.q0") -> np.ndarray:
        """The movable joints' entries of a configuration of the full model (locked joints included), shape (nv,)."""
        q_full = np.asarray(q_full, dtype=float)
        if q_full.shape != (len(self.full_joint_names),):
            raise ConfigError(field, f"expected {len(self.full_joint_names)} joint positions of the full model, got "
                              f"{q_full.size}")  # fmt: skip
        return np.array([q_full[self.full_joint_names.index(name)] for name in self.joint_names])

    def check_configuration(self, q: np.ndarray | Sequence[float], field: str = "robot.q0") -> np.ndarray:
        """Return ``q`` as a float array of shape (nv,) after checking it lies within the joint limits.

        Args:
            q: joint positions [rad] (revolute) or [m] (prismatic), nv values.
            field: dotted scenario field named in errors.

        Raises:
            ConfigError: ``q`` has the wrong length or a non-finite value, or a joint is outside [lower, upper]
                (the message names the joint, its value and its limits).
        """
        values = np.asarray(q, dtype=float)
        if values.shape != (self.nv,):
            raise ConfigError(
                field,
                f"expected {self.nv} joint positions ({', '.join(self.joint_names)}), got shape {values.shape}",
            )
        for k in range(self.nv):
            unit = "m" if self._prismatic[k] else "rad"
            if not np.isfinite(values[k]):
                raise ConfigError(field, f"joint {self.joint_names[k]!r} has the non-finite value {values[k]}")
            if not self.lower[k] <= values[k] <= self.upper[k]:
                raise ConfigError(
                    field,
                    f"joint {self.joint_names[k]!r} = {values[k]:.6g} [{unit}] is outside its limits "
                    f"[{self.lower[k]:.6g}, {self.upper[k]:.6g}] [{unit}]",
                )
        return values

    def geometry_link(self, index: int) -> str:
        """Name of the link (body frame) geometry object ``index`` of ``collision_model`` is attached to."""
        return str(self.model.frames[self.collision_model.geometryObjects[index].parentFrame].name)

    def self_collision_pairs(self) -> tuple[tuple[int, int], ...]:
        """Robot–robot geometry pairs to check for self-collision, as indices ``(a, b)``, ``a < b``.

        Every pair of ``collision_model.geometryObjects`` except those (i) whose links the SRDF disables (matched
        on each geometry's parent frame, the body frame named after its URDF link), (ii) on the same joint body
        (after locking, a locked link moves with its parent), (iii) on adjacent bodies (one's parent joint is the
        parent of the other's).
        """
        geoms = self.collision_model.geometryObjects
        links = [self.geometry_link(i) for i in range(len(geoms))]
        joints = [int(g.parentJoint) for g in geoms]
        parents = self.model.parents
        pairs = []
        for a in range(len(geoms)):
            for b in range(a + 1, len(geoms)):
                ja, jb = joints[a], joints[b]
                if ja == jb or parents[ja] == jb or parents[jb] == ja:
                    continue
                if frozenset((links[a], links[b])) in self.disabled_pairs:
                    continue
                pairs.append((a, b))
        return tuple(pairs)

    def _cylinders_to_capsules(self) -> None:
        """Replace every collision cylinder by a capsule of the same radius and full length.

        A capsule keeps the link's rounded ends and gives closed-form capsule–sphere distances in coal.
        ``coal.Capsule(radius, length)`` takes the full length of its segment (not half of it).
        """
        for geom in self.collision_model.geometryObjects:
            shape = geom.geometry
            if isinstance(shape, coal.Cylinder):
                geom.geometry = coal.Capsule(float(shape.radius), 2.0 * float(shape.halfLength))

    def _replace_meshes(self, collision: str) -> None:
        """Replace every collision mesh (``coal.BVHModelBase``) by its convex hull or a bounding capsule.

        A capsule's placement in the mesh frame is composed with the geometry object's placement in its joint
        frame. Primitives (boxes, spheres, capsules) are kept, except in ``capsules`` mode for a link made of
        several polytopes (meshes, boxes: the Panda's fingers are four boxes each): that link becomes one capsule
        bounding all of them, which keeps the pair count (and the step's cost) one per link.
        """
        if collision == "capsules":
            self._merge_polytope_links()
        for geom in self.collision_model.geometryObjects:
            shape = geom.geometry
            if not isinstance(shape, coal.BVHModelBase):
                continue
            if collision == "convex":
                geom.geometry = convex_hull(shape, geom.name)
            else:
                try:
                    capsule, placement = bounding_capsule(shape)
                except RobotModelError as exc:
                    raise RobotModelError(f"{geom.name}: {exc}") from None
                geom.geometry = capsule
                geom.placement = geom.placement * placement

    def _merge_polytope_links(self) -> None:
        """One bounding capsule per link whose collision geometries (two or more) are all meshes or boxes."""
        objects = list(self.collision_model.geometryObjects)
        by_link: dict[int, list[int]] = {}
        for i, geom in enumerate(objects):
            by_link.setdefault(int(geom.parentFrame), []).append(i)
        merged = {}
        for frame, indices in by_link.items():
            shapes = [objects[i].geometry for i in indices]
            if len(indices) < 2 or not all(isinstance(g, (coal.BVHModelBase, coal.Box)) for g in shapes):
                continue
            if len({objects[i].parentJoint for i in indices}) != 1:
                continue
            points = []
            for i in indices:
                geom = objects[i]
                local = _box_corners(geom.geometry) if isinstance(geom.geometry, coal.Box) else \
                    mesh_vertices(geom.geometry)  # fmt: skip
                points.append(local @ geom.placement.rotation.T + geom.placement.translation)  # in the joint frame
            radius, length, placement = fit_capsule(np.vstack(points))
            first = objects[indices[0]]
            capsule = pin.GeometryObject(first.name, first.parentJoint, first.parentFrame, placement,
                                         coal.Capsule(radius, length))  # fmt: skip
            merged[frame] = (indices, capsule)
        if not merged:
            return
        replaced = {i for indices, _ in merged.values() for i in indices}
        model = pin.GeometryModel()
        for i, geom in enumerate(objects):
            if i not in replaced:
                model.addGeometryObject(geom)
            elif i == min(merged[int(geom.parentFrame)][0]):
                model.addGeometryObject(merged[int(geom.parentFrame)][1])
        self.collision_model = model


def _box_corners(box: coal.Box) -> np.ndarray:
    """The 8 corners of a coal box in its frame [m], shape (8, 3)."""
    half = np.asarray(box.halfSide, dtype=float)
    return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half


def _first_line(exc: Exception) -> str:
    """First line of an exception's text, or its type name when it has none."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _read_srdf(model: pin.Model, path: Path) -> set[frozenset[str]]:
    """Load the SRDF's reference configurations into ``model`` and return the link pairs it disables."""
    if not path.is_file():
        raise RobotModelError(f"robot.srdf: SRDF file {str(path)!r} does not exist")
    try:
        root = ElementTree.parse(path).getroot()
        pin.loadReferenceConfigurations(model, str(path), False)
    except Exception as exc:  # ElementTree.ParseError, or Pinocchio's RuntimeError
        raise RobotModelError(f"robot.srdf: cannot parse SRDF {str(path)!r}: {_first_line(exc)}") from None
    return {
        frozenset((str(el.get("link1")), str(el.get("link2"))))
        for el in root.iter("disable_collisions")
        if el.get("link1") and el.get("link2")
    }


def _locking(
    model: pin.Model,
    locked_joints: Sequence[str],
    q_lock: np.ndarray | Sequence[float] | Mapping[str, float] | None,
    lock_reference: str | None,
) -> tuple[list[str], np.ndarray]:
    """Validate the joints to lock and the full-model configuration to hold them at, shape (nq,)."""
    if isinstance(locked_joints, str) or not all(isinstance(n, str) for n in locked_joints):
        raise ConfigError("robot.locked_joints", f"expected a list of joint names, got {locked_joints!r}")
    joint_names = [str(model.names[j]) for j in range(1, model.njoints)]
    unknown = [n for n in locked_joints if n not in joint_names]
    if unknown:
        raise ConfigError(
            "robot.locked_joints",
            f"unknown joint {unknown[0]!r}; joints of {model.name}: {', '.join(joint_names)}",
        )
    names = list(dict.fromkeys(locked_joints))  # drop repeats, keep the order
    if not names:
        return [], np.array(pin.neutral(model), dtype=float)
    references = {str(e.key()): np.array(e.data(), dtype=float) for e in model.referenceConfigurations}
    if lock_reference is not None and lock_reference not in references:
        raise ConfigError(
            "robot.lock_reference",
            f"unknown reference configuration {lock_reference!r}; the SRDF defines: "
            f"{', '.join(sorted(references)) or 'none (no SRDF given?)'}",
        )
    base = references[lock_reference] if lock_reference is not None else np.array(pin.neutral(model), dtype=float)
    if q_lock is None:
        q = base
    elif isinstance(q_lock, Mapping):
        q = base.copy()
        for name, value in q_lock.items():
            if name not in joint_names or model.joints[model.getJointId(name)].nq != 1:
                raise ConfigError(
                    "robot.q_lock", f"unknown 1-DoF joint {name!r}; joints of {model.name}: {', '.join(joint_names)}"
                )
            q[model.joints[model.getJointId(name)].idx_q] = float(value)
    else:
        q = np.asarray(q_lock, dtype=float)
        if q.shape != (model.nq,) or not np.all(np.isfinite(q)):
            raise ConfigError(
                "robot.q_lock", f"expected {model.nq} finite joint positions of the full model, got {q_lock!r}"
            )
    for name in names:
        joint = model.joints[model.getJointId(name)]
        lo = model.lowerPositionLimit[joint.idx_q : joint.idx_q + joint.nq]
        hi = model.upperPositionLimit[joint.idx_q : joint.idx_q + joint.nq]
        held = q[joint.idx_q : joint.idx_q + joint.nq]
        if joint.nq == joint.nv and not np.all((lo <= held) & (held <= hi)):
            raise ConfigError(
                "robot.q_lock",
                f"locked joint {name!r} = {held.tolist()} is outside its limits [{lo.tolist()}, {hi.tolist()}]",
            )
    return names, q
