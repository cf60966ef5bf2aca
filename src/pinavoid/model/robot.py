"""A robot: Pinocchio's kinematic/dynamic model and collision geometry, loaded from a URDF."""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from ..errors import ConfigError, FrameNotFound, RobotModelError
from .planar import planar_urdf

#: Task axes a task string may name, and the row of the 6-D LOCAL_WORLD_ALIGNED frame Jacobian each selects.
TASK_AXES = {"x": 0, "y": 1, "z": 2}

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


def parse_task(task: str, field: str = "robot.task") -> tuple[int, ...]:
    """Rows of the 6-D frame Jacobian a task string selects: ``"xy"`` -> ``(0, 1)``, ``"xyz"`` -> ``(0, 1, 2)``."""
    if not isinstance(task, str) or not task or any(c not in TASK_AXES for c in task) or len(set(task)) != len(task):
        raise ConfigError(
            field,
            f"unknown task {task!r}; allowed: a non-empty set of position axes from 'xyz' such as 'xy' or 'xyz' "
            "(orientation tasks such as 'pose' are not supported yet)",
        )
    return tuple(TASK_AXES[c] for c in task)


class Robot:
    """Kinematic/dynamic model (Pinocchio ``Model``) and collision ``GeometryModel`` of a URDF robot.

    Attributes:
        urdf_path: the URDF file loaded.
        model: Pinocchio model; its ``gravity`` is set from the ``gravity`` argument.
        collision_model: collision geometry of the links (URDF cylinders turned into capsules if ``capsules``).
        visual_model: visual geometry.
        nv: number of velocity coordinates (joints) [-].
    """

    def __init__(
        self,
        urdf: str | Path,
        *,
        gravity: np.ndarray | list[float] | None = None,
        capsules: bool = True,
        package_dirs: list[str] | None = None,
        field: str = "robot.urdf",
    ) -> None:
        path = Path(urdf)
        if not path.is_file():
            raise RobotModelError(f"{field}: URDF file {str(path)!r} does not exist")
        try:
            # the URDF's own folder first, so meshes given relative to it load
            dirs = [str(path.resolve().parent), *(package_dirs or [])]
            model, collision_model, visual_model = pin.buildModelsFromUrdf(str(path), dirs)
        except Exception as exc:  # Pinocchio raises ValueError/RuntimeError with multi-line text
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise RobotModelError(f"{field}: cannot parse URDF {str(path)!r}: {first}") from None
        multi = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nv != 1 or model.joints[j].nq != 1]
        if multi:
            raise RobotModelError(
                f"{field}: {path.name} has joints that are not 1-DoF revolute/prismatic ({', '.join(multi)}: "
                "continuous, floating or planar); only revolute and prismatic joints are supported"
            )
        if model.nv == 0:
            raise RobotModelError(f"{field}: {path.name} has no movable joint")
        self.urdf_path = path
        self.model = model
        self.collision_model = collision_model
        self.visual_model = visual_model
        if gravity is not None:
            self.model.gravity.linear = np.asarray(gravity, dtype=float)
        if capsules:
            self._cylinders_to_capsules()

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    @property
    def frame_names(self) -> list[str]:
        return [f.name for f in self.model.frames]

    def frame_id(self, name: str, field: str = "robot.task_frame") -> int:
        """Index of frame ``name``; raises :class:`FrameNotFound` listing the frames that exist."""
        if not isinstance(name, str) or not self.model.existFrame(name):
            raise FrameNotFound(str(name), self.frame_names, field)
        return int(self.model.getFrameId(name))

    def support_mask(self, joint_id: int) -> np.ndarray:
        """Boolean mask of shape (nv,): the velocity coordinates that move joint ``joint_id``'s body."""
        mask = np.zeros(self.model.nv, dtype=bool)
        for j in self.model.supports[joint_id]:
            if j == 0:
                continue
            jm = self.model.joints[j]
            mask[jm.idx_v : jm.idx_v + jm.nv] = True
        return mask

    def _cylinders_to_capsules(self) -> None:
        """Replace every collision cylinder by a capsule of the same radius and full length.

        A capsule keeps the link's rounded ends and gives closed-form capsule–sphere distances in coal.
        ``coal.Capsule(radius, length)`` takes the full length of its segment (not half of it).
        """
        for geom in self.collision_model.geometryObjects:
            shape = geom.geometry
            if isinstance(shape, coal.Cylinder):
                geom.geometry = coal.Capsule(float(shape.radius), 2.0 * float(shape.halfLength))
