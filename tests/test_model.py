import coal
import numpy as np
import pinocchio as pin
import pytest

from pinavoid.errors import ConfigError, FrameNotFound, RobotModelError
from pinavoid.model import Robot, planar_urdf, resolve_urdf, write_planar_urdf
from pinavoid.tasks import task_rows


def test_planar10_matches_the_paper(robot):
    model = robot.model
    assert model.nv == 10
    # 10 rods of 1 kg plus the 1 kg tip load
    assert sum(inertia.mass for inertia in model.inertias) == pytest.approx(11.0)
    link1 = model.inertias[1]
    assert link1.lever == pytest.approx([0.5, 0.0, 0.0])
    assert link1.inertia[2, 2] == pytest.approx(1.0 / 12.0)
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.zeros(10))
    assert data.oMf[robot.frame_id("tip")].translation == pytest.approx([10.0, 0.0, 0.0])


def test_links_are_full_length_capsules(robot):
    assert robot.collision_model.ngeoms == 10
    for geom in robot.collision_model.geometryObjects:
        assert isinstance(geom.geometry, coal.Capsule)
        assert geom.geometry.radius == pytest.approx(0.05)
        assert 2 * geom.geometry.halfLength == pytest.approx(1.0)


def test_cylinders_kept_when_capsules_off():
    robot = Robot(resolve_urdf("planar10"), capsules=False)
    assert all(isinstance(g.geometry, coal.Cylinder) for g in robot.collision_model.geometryObjects)


@pytest.mark.parametrize("n", [1, 3, 20])
def test_generated_chains_load(tmp_path, n):
    path = write_planar_urdf(tmp_path / f"p{n}.urdf", n, link_length=0.5)
    robot = Robot(path)
    assert robot.nv == n
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.zeros(n))
    assert data.oMf[robot.frame_id("tip")].translation[0] == pytest.approx(0.5 * n)


def test_planar_name_generated_on_demand():
    assert Robot(resolve_urdf("planar4")).nv == 4


def test_generator_rejects_bad_parameters():
    with pytest.raises(ConfigError, match="n"):
        planar_urdf(0)
    with pytest.raises(ConfigError, match="link_mass"):
        planar_urdf(3, link_mass=-1.0)


def test_bad_urdfs(tmp_path):
    with pytest.raises(RobotModelError, match="does not exist"):
        Robot(tmp_path / "missing.urdf")
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(RobotModelError, match="cannot parse"):
        Robot(broken)


def test_unknown_frame_lists_frames(robot):
    with pytest.raises(FrameNotFound, match=r"available frames: .*tip"):
        robot.frame_id("hand")


def test_task_rows():
    assert task_rows("xy") == (0, 1)
    assert task_rows("xyz") == (0, 1, 2)
    assert task_rows("pose") == (0, 1, 2, 3, 4, 5)
    with pytest.raises(ConfigError, match=r"robot\.task: unknown task 'xw'; allowed: pose"):
        task_rows("xw")
