"""µs per control step of the field's obstacle-avoidance controllers next to pinavoid's, in one process.

The scene is that of roboticstoolbox-python's ``examples/neo.py``: the Panda at its ready pose
``qr = [0, -0.3, 0, -2.2, 0, 2, π/4]``, two balls (r = 5 cm) moving at 0.2 m/s along −y, and a target 0.1 m above
(0.6, −0.2, 0) with the hand's orientation at ``qr``. The 5-obstacle rows add a ball, a box and a horizontal bar.

Every controller is stepped on the same sampled states (t, q, q̇, the obstacles' poses and velocities), one every
10 ms (the period of the NEO example): those of NEO's own closed loop on the 5-obstacle scene from ``qr`` (the arm
moves to the target while the balls pass it), or with ``--states ready`` the ready pose held while the balls move.
A step is everything from the measured state to the command, the obstacles' poses handed in each call:

- **NEO** (Haviland & Corke 2021, roboticstoolbox's implementation): the example's QP in (q̇, slack) — the hand's
  spatial velocity from ``p_servo`` as an equality, the joint-limit velocity dampers, a velocity damper per robot
  collision shape (its cylinders and spheres, ``panda_link1`` to ``panda_hand``) per obstacle within 0.3 m, the
  manipulability gradient in the cost — solved by quadprog. It has no self-collision term. Output: q̇.
- **pink** (differential IK on Pinocchio): a pose task on ``panda_hand_tcp`` and a posture task, its configuration
  and velocity limits, a ``SelfCollisionBarrier`` over the same pairs as pinavoid's (robot–robot and, the obstacles
  added to its collision model as fixed geometries, robot–obstacle) and a ``PositionBarrier`` keeping the hand
  above z = 5 cm, solved by quadprog. Output: q̇.
- **pinavoid**: ``AvoidanceController.step`` (force strategy, pose task, K_prox = 0.3 m like NEO's influence
  distance unless ``--kprox``, self-collision on), the Panda's collision meshes as capsules (and, for comparison,
  convex hulls). Output: τ.

The controllers take turns over the same states each round (round-robin, so each sees the same machine load); a
row is the median over the rounds of the mean µs per step, and the cost of a simulated second at a 1 kHz control
rate (1000 steps). Needs the optional ``bench`` extra (``pip install -e ".[bench]"``); a missing package gives a
"skipped" row.

    python benchmarks/field.py [--rounds 5] [--samples 400] [--states neo|ready] [--kprox 0.3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pinavoid import load_scenario, scenario_from_dict
from pinavoid.control import AvoidanceController
from pinavoid.distance import ObstacleState
from pinavoid.tasks import Target

QR = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, np.pi / 4]  # roboticstoolbox's Panda.qr [rad]
TARGET = [0.6, -0.2, 0.1]  # NEO's Tep: the target sphere's centre raised by 0.1 m [m]
NEO_BALLS = [
    {"name": "s0", "shape": "sphere", "position": [0.52, 0.4, 0.3], "radius": 0.05,
     "motion": {"kind": "linear", "velocity": [0.0, -0.2, 0.0]}},
    {"name": "s1", "shape": "sphere", "position": [0.1, 0.35, 0.65], "radius": 0.05,
     "motion": {"kind": "linear", "velocity": [0.0, -0.2, 0.0]}},
]  # fmt: skip
EXTRA = [
    {"name": "ball", "shape": "sphere", "position": [0.45, -0.30, 0.55], "radius": 0.06},
    {"name": "crate", "shape": "box", "position": [0.65, -0.50, 0.15], "size": [0.2, 0.2, 0.3]},
    {"name": "bar", "shape": "cylinder", "position": [-0.35, 0.0, 0.9], "rpy": [np.pi / 2, 0.0, 0.0], "radius": 0.03,
     "length": 0.8},
]  # fmt: skip
INFLUENCE, SAFE = 0.3, 0.05  # NEO's influence and stopping distances [m]
SAMPLE_PERIOD = 0.01  # [s] between sampled states: the NEO example's step


KPROX = [INFLUENCE]  # pinavoid's K_prox [m] (--kprox)


def scenario(n_obstacles: int, collision: str = "capsules", dynamics: str = "pinocchio"):
    """The scene for pinavoid: the Panda from ``qr`` with a pose task to NEO's target, ``n_obstacles`` (2 or 5), on
    Pinocchio's or the compiled dynamics (``sim.dynamics``)."""
    base = load_scenario("panda-pose-ball")
    config = base.config
    document = {
        **config,
        "robot": {**config["robot"], "collision": collision, "self_collision": True, "q0": QR},
        "path": {"waypoints": [TARGET], "duration": 3.0},
        "obstacles": [*NEO_BALLS, *EXTRA][:n_obstacles],
        "control": {**config["control"], "Kprox": KPROX[0], "Ks": 200.0},
        "sim": {**config["sim"], "duration": 4.0, "dynamics": dynamics},
    }
    return scenario_from_dict(document, base_dir=base.base_dir)


@dataclass
class Sample:
    t: float
    q: np.ndarray
    dq: np.ndarray
    obstacles: list[ObstacleState]
    target: Target  # pinavoid's reference at t (its path evaluated ahead, as `Simulation.run` does)


def samples(count: int, ready: bool = False) -> tuple[list[Sample], str]:
    """``count`` states 10 ms apart and where they come from: NEO's closed loop on its scene with the 5 obstacles
    (q += q̇ Δt, as the example's simulator does), or, with ``ready`` or without roboticstoolbox, the ready pose
    held while the obstacles move."""
    own = AvoidanceController.from_scenario(scenario(5))
    obstacles, reference = own.distances.obstacles, own.controller.reference
    assert reference is not None
    q, dq = np.array(QR), np.zeros(7)
    neo = Neo(5) if neo_missing() is None and not ready else None
    out = []
    for k in range(count):
        t = k * SAMPLE_PERIOD
        s = Sample(t, q.copy(), dq.copy(), [o.state(t) for o in obstacles], reference(t))
        out.append(s)
        if neo is not None:
            dq = neo.command(s)[0]
            q = q + dq * SAMPLE_PERIOD
    source = "NEO's closed loop (5 obstacles)" if neo is not None else "the ready pose held"
    return out, source


@dataclass
class Row:
    controller: str
    n_obstacles: int
    self_collision: str
    step: Callable[[Sample], int] | None  # returns the number of distance constraints active in the step
    note: str = ""


def pinavoid_row(n_obstacles: int, collision: str, ahead: bool = True, dynamics: str = "pinocchio") -> Row:
    """``ahead``: the target handed in (evaluated before the loop); else the step evaluates the path at t."""
    controller = AvoidanceController.from_scenario(scenario(n_obstacles, collision, dynamics))
    d = controller.distances

    def step(s: Sample) -> int:
        controller.step(s.t, s.q, s.dq, s.obstacles[:n_obstacles], target=s.target if ahead else None)
        return controller.n_critical

    note = f"{d.n_obstacle_pairs} + {d.n_self_pairs} pairs" + ("" if ahead else "; path evaluated in the step")
    if dynamics != "pinocchio":
        note += f"; sim.dynamics = {dynamics}" + (" (compiled step)" if controller.compiled else "")
    return Row(f"pinavoid ({collision})", n_obstacles, "on", step, note)


class Neo:
    """NEO's controller on its scene (roboticstoolbox's Panda, the obstacles as its collision shapes)."""

    def __init__(self, n_obstacles: int) -> None:
        import qpsolvers
        import roboticstoolbox as rtb
        import spatialgeometry as sg

        self.rtb, self.qpsolvers = rtb, qpsolvers
        self.panda = panda = rtb.models.Panda()
        self.start, self.end = panda.link_dict["panda_link1"], panda.link_dict["panda_hand"]
        self.Tep = panda.fkine(panda.qr)
        self.Tep.A[:3, 3] = TARGET
        self.shapes = []
        for spec in [*NEO_BALLS, *EXTRA][:n_obstacles]:
            if spec["shape"] == "sphere":
                self.shapes.append(sg.Sphere(radius=spec["radius"]))
            elif spec["shape"] == "box":
                self.shapes.append(sg.Cuboid(scale=spec["size"]))
            else:
                self.shapes.append(sg.Cylinder(radius=spec["radius"], length=spec["length"]))
        n = 7
        self.lb = -np.r_[panda.qdlim[:n], 10 * np.ones(6)]
        self.ub = np.r_[panda.qdlim[:n], 10 * np.ones(6)]
        self.failures = 0

    def command(self, s: Sample) -> tuple[np.ndarray, int]:
        """q̇ [rad/s] and the number of collision dampers of the step at state ``s``."""
        panda, n = self.panda, 7
        # the robot's and the obstacles' poses, as the example's simulator (Swift) sets them
        panda.q = s.q
        panda._update_link_tf(s.q)
        panda.links[0].update()
        for shape, state in zip(self.shapes, s.obstacles, strict=False):
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = state.rotation, state.position
            shape.T = T
            shape.v = np.r_[state.velocity, state.angular_velocity]
            shape.update()
        # the example's step
        Te = panda.fkine(s.q)
        eTep = Te.inv() * self.Tep
        e = np.sum(np.abs(np.r_[eTep.t, eTep.rpy() * np.pi / 180]))
        v, _ = self.rtb.p_servo(Te, self.Tep, 0.5, 0.05)
        Q = np.eye(n + 6)
        Q[:n, :n] *= 0.01
        Q[n:, n:] = (1 / e) * np.eye(6)
        Aeq = np.c_[panda.jacobe(s.q), np.eye(6)]
        beq = v.reshape((6,))
        Ain = np.zeros((n + 6, n + 6))
        bin = np.zeros(n + 6)
        Ain[:n, :n], bin[:n] = panda.joint_velocity_damper(s.q, ps=0.05, pi=0.9, n=n)
        active = 0
        for shape in self.shapes:
            c_Ain, c_bin = panda.link_collision_damper(shape, s.q, INFLUENCE, SAFE, 1.0, start=self.start,
                                                       end=self.end)  # fmt: skip
            if c_Ain is not None and c_bin is not None:
                active += len(c_bin)
                Ain = np.r_[Ain, np.c_[c_Ain, np.zeros((c_Ain.shape[0], 6))]]
                bin = np.r_[bin, c_bin]
        c = np.r_[-panda.jacobm(s.q).reshape((n,)), np.zeros(6)]
        x = self.qpsolvers.solve_qp(Q, c, Ain, bin, Aeq, beq, lb=self.lb, ub=self.ub, solver="quadprog")
        if x is None:
            self.failures += 1
            return np.zeros(n), active
        return x[:n], active


def neo_missing() -> str | None:
    """Why NEO cannot run here, or None."""
    try:
        import qpsolvers
        import roboticstoolbox  # noqa: F401
        import spatialgeometry  # noqa: F401
        import spatialmath  # noqa: F401
    except ImportError as exc:
        return f"skipped: {exc.name} not installed"
    if "quadprog" not in qpsolvers.available_solvers:
        return "skipped: quadprog not installed"
    return None


def neo_row(n_obstacles: int) -> Row:
    missing = neo_missing()
    if missing is not None:
        return Row("NEO (roboticstoolbox)", n_obstacles, "—", None, missing)
    neo = Neo(n_obstacles)
    return Row("NEO (roboticstoolbox)", n_obstacles, "—", lambda s: neo.command(s)[1], "velocity dampers, quadprog")


def pink_row(n_obstacles: int, held: bool = False) -> Row:
    """``held``: the states share one q; pink's barriers cache their values and Jacobians on q, so they are then
    computed once (and do not follow the moving obstacles)."""
    try:
        import pink
        import qpsolvers
        from pink.barriers import PositionBarrier, SelfCollisionBarrier
        from pink.tasks import FrameTask, PostureTask
    except ImportError as exc:
        return Row("pink (diff. IK)", n_obstacles, "on", None, f"skipped: {exc.name} not installed")
    if "quadprog" not in qpsolvers.available_solvers:
        return Row("pink (diff. IK)", n_obstacles, "on", None, "skipped: quadprog not installed")
    # pinavoid's Panda (Pinocchio model, capsules) and its pairs: the obstacles are fixed geometries there
    own = AvoidanceController.from_scenario(scenario(n_obstacles)).distances
    model = own.robot.model
    geometry = own.geometry_model.copy()
    ids = [geometry.getGeometryId(o.name) for o in own.obstacles]
    q0 = np.array(QR)
    configuration = pink.Configuration(model, model.createData(), q0, collision_model=geometry)
    hand = FrameTask("panda_hand_tcp", position_cost=1.0, orientation_cost=1.0)
    target = configuration.get_transform_frame_to_world("panda_hand_tcp").copy()
    target.translation = np.array(TARGET)
    hand.set_target(target)
    posture = PostureTask(cost=1e-3)
    posture.set_target(q0)
    pairs = len(geometry.collisionPairs)
    barriers = [
        SelfCollisionBarrier(n_collision_pairs=pairs, gain=20.0, safe_displacement_gain=1.0, d_min=SAFE),
        PositionBarrier("panda_hand_tcp", indices=[2], p_min=np.array([0.05]), gain=100.0),
    ]
    tasks = [hand, posture]

    def step(s: Sample) -> int:
        for gid, state in zip(ids, s.obstacles, strict=False):
            geometry.geometryObjects[gid].placement = pin.SE3(state.rotation, state.position)
        configuration.update(s.q)
        pink.solve_ik(configuration, tasks, 1e-3, solver="quadprog", barriers=barriers, safety_break=False)
        return pairs

    note = f"barrier over {pairs} pairs, quadprog" + ("; q held: barriers cached, not recomputed" if held else "")
    return Row("pink (diff. IK)", n_obstacles, "on", step, note)


def measure(rows: Sequence[Row], states: Sequence[Sample], rounds: int) -> dict[int, tuple[float, float]]:
    """Median µs per step and mean active constraints per step of each runnable row, round-robin."""
    runnable = [i for i, r in enumerate(rows) if r.step is not None]
    times: dict[int, list[float]] = {i: [] for i in runnable}
    active: dict[int, float] = {}
    clock = time.perf_counter
    for i in runnable:  # warm-up: first calls (numba loads, caches, solver set-up)
        step = rows[i].step
        assert step is not None
        for s in states[:20]:
            step(s)
    for _ in range(rounds):
        for i in runnable:
            step = rows[i].step
            assert step is not None
            count = 0
            t0 = clock()
            for s in states:
                count += step(s)
            times[i].append((clock() - t0) / len(states) * 1e6)
            active[i] = count / len(states)
    return {i: (statistics.median(times[i]), active[i]) for i in runnable}


def min_clearance(states: Sequence[Sample]) -> tuple[float, float]:
    """The smallest robot–obstacle and robot–robot clearance [m] along ``states`` (pinavoid's capsules)."""
    controller = AvoidanceController.from_scenario(scenario(5))
    low = [np.inf, np.inf]
    for s in states:
        controller.step(s.t, s.q, s.dq, s.obstacles)
        assert controller.proximity is not None
        low = [min(low[0], controller.proximity.clearance), min(low[1], controller.proximity.self_clearance)]
    return low[0], low[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="rounds over the sampled states [-]")
    parser.add_argument("--samples", type=int, default=400, help="sampled states, 10 ms apart [-]")
    parser.add_argument("--states", choices=("neo", "ready"), default="neo",
                        help="NEO's closed loop from the ready pose, or the ready pose held [neo]")  # fmt: skip
    parser.add_argument(
        "--kprox",
        type=float,
        default=INFLUENCE,
        help="pinavoid's K_prox [m] (default 0.3, NEO's influence distance; its Panda scenes use 0.1)",
    )
    args = parser.parse_args()
    KPROX[0] = args.kprox
    states, source = samples(args.samples, args.states == "ready")
    rows = [
        neo_row(2),
        neo_row(5),
        pink_row(5, held=args.states == "ready" or neo_missing() is not None),
        pinavoid_row(2, "capsules"),
        pinavoid_row(5, "capsules"),
        pinavoid_row(5, "convex"),
        pinavoid_row(5, "capsules", ahead=False),
        pinavoid_row(5, "capsules", dynamics="compiled"),
    ]
    costs = measure(rows, states, args.rounds)
    clearance = min_clearance(states)
    reference = 4  # pinavoid (capsules), 5 obstacles
    ref = costs[reference][0]
    print(f"{len(states)} states of {source}, t = 0–{states[-1].t:.2f} s; {args.rounds} rounds; pinavoid's K_prox "
          f"{args.kprox:g} m; ratio to pinavoid (capsules, self-collision on, 5 obstacles)")  # fmt: skip
    print(f"along them (pinavoid's capsules): min clearance {clearance[0]:+.3f} m, min self-clearance "
          f"{clearance[1]:+.3f} m")  # fmt: skip
    header = f"{'controller':<22} {'obst.':>5} {'self':>4} {'µs/step':>9} {'s/sim s':>8} {'ratio':>6} {'active':>6}"
    print(header + "  notes")
    for i, row in enumerate(rows):
        lead = f"{row.controller:<22} {row.n_obstacles:>5} {row.self_collision:>4}"
        if i not in costs:
            print(f"{lead} {'—':>9} {'—':>8} {'—':>6} {'—':>6}  {row.note}")
            continue
        us, active = costs[i]
        print(f"{lead} {us:9.1f} {us / 1e3:8.3f} {us / ref:5.1f}× {active:6.1f}  {row.note}")
    print("s/sim s: one simulated second at 1 kHz (1000 steps); active: distance constraints or critical points "
          "per step (pink: every pair is a barrier row)")  # fmt: skip
    neo5 = next((i for i, r in enumerate(rows) if r.controller.startswith("NEO") and r.n_obstacles == 5), None)
    compiled = next(i for i, r in enumerate(rows) if "sim.dynamics = compiled" in r.note)
    if neo5 in costs:
        print(f"NEO (5 obstacles) / pinavoid (capsules, self-collision on, 5 obstacles): "
              f"{costs[neo5][0] / ref:.1f}× (target ≥ 30×); with sim.dynamics = compiled: "
              f"{costs[neo5][0] / costs[compiled][0]:.1f}×")  # fmt: skip


if __name__ == "__main__":
    main()
