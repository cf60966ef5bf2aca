"""pinavoid's controller inside a simulation loop written with MuJoCo's own Python API, as a user would write it.

The moving-obstacle scene: a ball comes down across the 10-R arm at 1.2 m/s while the tip holds its place. MuJoCo
simulates the arm and the ball and resolves any contact (``sim.contact = "compliant"``); the ball is a mocap body
that the loop moves along the scene's scripted path. The controller gets only what the loop hands it: the joint
state from ``data.qpos``/``data.qvel`` and the ball's pose read back from MuJoCo's mocap data (its velocity by a
finite difference), through ``tau = controller.step(t, q, dq, obstacles)``. The clearance is MuJoCo's
(``mj_geomDistance`` between the links and the ball).

    python examples/mujoco_loop.py                   # the scene's 4 s with the force strategy: the arm keeps clear
    python examples/mujoco_loop.py --strategy none   # no avoidance: the ball hits and pushes the arm
    python examples/mujoco_loop.py --viewer          # watch it in MuJoCo's viewer
"""

from __future__ import annotations

import argparse
import math
import time

import mujoco
import numpy as np

from pinavoid import build_simulation, load_scenario
from pinavoid.control import AvoidanceController
from pinavoid.distance import ObstacleState
from pinavoid.sim.mujoco_engine import MujocoPlant


def main(argv: list[str] | None = None) -> float:
    """Run the loop; return the minimum clearance between the links and the ball [m] (negative: penetration)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: the scene's)")
    parser.add_argument("--strategy", default=None, help="force | velocity-mk | velocity-pinv | none | ...")
    parser.add_argument("--viewer", action="store_true", help="show MuJoCo's passive viewer (real time)")
    args = parser.parse_args(argv)

    # pinavoid's side: the scene, its controller, and the scene as a MuJoCo model (MJCF text: plant.xml)
    scenario = load_scenario("moving-obstacle").with_overrides(sim={"contact": "compliant"})
    controller = AvoidanceController.from_scenario(scenario, args.strategy)
    sim = build_simulation(scenario, args.strategy)
    model = MujocoPlant.from_simulation(sim).mj_model
    data = mujoco.MjData(model)

    # MuJoCo's side: addresses by name, once
    robot, ball = sim.distances.robot, sim.distances.obstacles[0]
    qadr = np.array([model.joint(name).qposadr[0] for name in robot.joint_names])
    vadr = np.array([model.joint(name).dofadr[0] for name in robot.joint_names])
    mocap = int(model.body(ball.name).mocapid[0])
    ball_geom = model.geom(ball.name).id
    link_geoms = [model.geom(g.name).id for g in robot.collision_model.geometryObjects]
    period = sim.dt  # control period [s]; MuJoCo's timestep is period / substeps
    substeps = max(round(period / model.opt.timestep), 1)
    duration = args.duration if args.duration is not None else scenario.config["sim"]["duration"]

    data.qpos[qadr] = sim.q0
    mujoco.mj_forward(model, data)
    previous = data.mocap_pos[mocap].copy()
    rotation = np.zeros(9)
    closest, peak_force, wrench = math.inf, 0.0, np.zeros(6)
    viewer = None
    if args.viewer:
        from mujoco import viewer as mujoco_viewer

        viewer = mujoco_viewer.launch_passive(model, data)
    start = time.perf_counter()
    for k in range(round(duration / period)):
        t = k * period
        # the world: the ball follows its scripted path (in a lab it would move by itself)
        data.mocap_pos[mocap] = ball.state(t).position
        mujoco.mj_kinematics(model, data)  # geom poses at (q, t), for the clearance below
        closest = min(closest, *(mujoco.mj_geomDistance(model, data, g, ball_geom, 1.0, None) for g in link_geoms))
        # the sensor: the ball's pose from MuJoCo's mocap data, its velocity by a backward difference
        position = data.mocap_pos[mocap].copy()
        mujoco.mju_quat2Mat(rotation, data.mocap_quat[mocap])
        sensed = ObstacleState(position, rotation.reshape(3, 3).copy(), (position - previous) / period, np.zeros(3))
        previous = position
        # the controller: joint torques from (t, q, dq) and the sensed ball; the joints' viscous friction is the
        # model's joint damping, so τ is all the loop applies
        data.qfrc_applied[vadr] = controller.step(t, data.qpos[qadr], data.qvel[vadr], [sensed])
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        for i in range(data.ncon):  # the contacts MuJoCo resolved in the last step
            mujoco.mj_contactForce(model, data, i, wrench)
            peak_force = max(peak_force, wrench[0])
        if viewer is not None:
            if not viewer.is_running():
                break
            viewer.sync()
            time.sleep(max(0.0, (k + 1) * period - (time.perf_counter() - start)))
    strategy = args.strategy or scenario.config["control"]["strategy"]
    print(f"moving-obstacle, strategy {strategy}, {duration:g} s in MuJoCo {mujoco.__version__}: minimum clearance "
          f"{closest * 1e3:.1f} mm, peak contact force {peak_force:.1f} N")  # fmt: skip
    return closest


if __name__ == "__main__":
    main()
