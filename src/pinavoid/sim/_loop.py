"""The compiled closed loop of :mod:`pinavoid.sim.fused`: whole control steps in one compiled call.

One step is the simulator's (:meth:`pinavoid.sim.Simulation.run`), in the same order and through the same kernels:
the state's dynamic terms and the kinematics (``dynamics._kernels._state_terms``); the distances
(:func:`pinavoid.distance._pairs.critical_points`: sphere, capsule and half-space pairs in closed form, two polytopes
by the compiled GJK, coal's own for the other pairs, the caller's between two calls), the critical points' Jacobians
and their obstacles' velocities; the controller's step (:func:`pinavoid.control.step.control_row`: the task of
Eq. 12, the term table's null-space and torque terms, Eq. 15 — the same kernels
:class:`~pinavoid.control.PriorityController` calls term by term — and the log's row); the plant's step
(``dynamics._kernels.rk4`` or ``semi_implicit_euler``; with contact or pushes ``sim._contact.world_step``, their
torques at every stage). This module owns no law: it composes distances, the
controller step and the plant. Each step's row of the log goes where the simulator puts it.

The pairs' tables are :mod:`pinavoid.distance._pairs`' (built by
:class:`~pinavoid.distance.compiled.CompiledPairs`). A run whose controller senses the obstacles (rate, latency,
noise) gets their sensed states as the movers' motion; :func:`true_rows` then writes its log's distances from the
true world (a second :func:`~pinavoid.distance._pairs.critical_points` on its own tables), as the per-step loop's.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..control.step import (  # noqa: F401 (the statuses and the log's scalars, shared with the simulator)
    CLEARANCE,
    COAL_PAIRS,
    ENERGY,
    KINETIC_ENERGY,
    N_CRITICAL,
    OK,
    SCALARS,
    SELF_CLEARANCE,
    STATE,
    TORQUE,
    WIDEN,
    control_row,
    frame_jacobians,
    workspace,
)
from ..control.step import SINGULAR_TASK as SINGULAR  # noqa: F401 (the simulator's)
from ..distance._pairs import (  # noqa: F401 (the geometry table's columns and kinds, the pieces: for the tests)
    AXIS,
    BOUND,
    CENTRE,
    COAL,
    HALF,
    HALFSPACE,
    JOINT,
    KIND,
    RADIUS,
    ROTATION,
    SEGMENT,
    TRANSLATION,
    critical_points,
    pair_distance,
    place,
    place_all,
    warm,
)
from ..dynamics._kernels import _kinematics, _state_terms, rk4, semi_implicit_euler
from ._contact import PLANT_COAL, world_step
from ._kernels import saturate

#: the integrators (``sim.integrator``)
RK4, EULER = 0, 1


@njit(cache=True, error_model="numpy")
def run_steps(models: tuple, geometry: tuple, controller: tuple, table: tuple, plant: tuple, reference: tuple,
              logs: tuple, work: tuple, movers: tuple, q: np.ndarray, dq: np.ndarray, start: int, stop: int,
              resume: bool) -> tuple[int, int]:  # fmt: skip
    """Steps of rows ``start`` .. ``stop − 1`` of the log from (``q``, ``dq``) (updated in place to the state after
    the last step done); returns (status, the row it stopped at: ``stop`` when OK; the row of the failed step
    otherwise, written up to its failure).

    ``models``: (P, T) of the controller's model (its state's dynamics and kinematics), then the plant's.
    ``geometry``: (G, ``pairs``, each pair's K_prox, the joints moving each pair's robot point and its other point
    (masks), whether a pair is robot–robot, the number of robot–obstacle pairs). ``controller`` and ``table``: the
    controller's parameters and its term table, as :func:`pinavoid.control.step.controller_step` takes them.
    ``plant``: (whether to integrate (0: the torques of one step only; ``q``, ``dq`` stay), the integrator, its
    substeps, its step h [s], the kinetic energy bound [J], its friction B_v, its effort limits τ_max (inf: none),
    its world: contact and pushes, :func:`pinavoid.sim._contact.world_step`'s tables, whose first entry says whether
    there is one; :data:`~pinavoid.sim._contact.PLANT_COAL`: the caller makes row ``j``'s plant step, the controller's
    row written, ``q`` and ``dq`` those before it).
    ``reference``: the rows' x_d, ẋ_d, ẍ_d and R_d (rows, 3, 3; a pose task's). ``logs``: the simulator's arrays (q,
    q̇, x, the orientation error, φ̇, the critical pairs and distances, the scalars, the (6, n) terms) and each term's
    value by table row (T, rows, n).

    ``work``: the step's workspace (the state's terms, the kinematics, the geometries' poses, every pair's distance
    (NaN: not computed), nearest points and normal, ``need``). A pair with a geometry of kind :data:`COAL`
    (``pairs[:, 2]``) that may be within its K_prox or nearer than its kind's nearest is listed in ``need`` (its
    count in ``need[-1]``) and the call returns :data:`COAL_PAIRS` at that step, its kinematics done: the caller
    writes those pairs' ``values`` and ``nearest`` (coal's) and calls again from that row with ``resume``.

    ``movers``: (the geometries of the obstacles that move, placed at each step j by ``motion[j, i]`` (rotation
    row-major, position, velocity, angular velocity: the obstacle's state at that step's time); ``planes`` (k, 4):
    a half-space's normal in its own frame and 1 (0 for other shapes); ``motion``; ``pair_moving`` (pairs,): the
    index among them of each pair's obstacle (−1: none, or it does not move), whose twist gives the velocity v₂ of
    its nearest point (the damped forces' ḋ, a velocity strategy's approach speed)).
    """
    P, T, plant_P, plant_T = models
    G = geometry[0]
    integrate, integrator, substeps, h, max_energy, plant_friction, effort, world = plant
    st, oR, op, S, v, Sd, Y, ends, poses, values, nearest, need = work
    n, m = q.shape[0], controller[2].shape[0]
    applied = np.empty(n)
    state = np.empty((2, n))
    cwork = workspace(n, m)
    pair_work = (ends, poses, values, nearest, need)
    for j in range(start, stop):
        resumed = resume and j == start  # the step's kinematics and distances are in the workspace, coal's added
        if not resumed:
            energy = _state_terms(P, T, q, dq, st, oR, op, S, v, Sd, Y)  # and the kinematics (Y: scratch)
            logs[7][j, KINETIC_ENERGY] = energy
            if integrate and not energy <= max_energy:  # (the controller alone: its torques, as compute's)
                return ENERGY, j
            place_all(G, oR, op, ends, poses, movers, j)  # the moving obstacles where their motion puts them
        status = control_row(controller, table, (P, st, oR, op, S, v, Sd, q, dq), reference, geometry, pair_work,
                             movers, j, resumed, logs, cwork)  # fmt: skip
        if status != OK:
            return status, j
        if not integrate:
            continue
        saturate(logs[8][j, 0], effort, applied)
        if world[0]:  # contact and pushes at every stage (sim._contact), the contact's log row
            if not world_step(plant_P, plant_T, q, dq, applied, plant_friction, h, substeps, integrator, world, j,
                              state):  # fmt: skip
                return PLANT_COAL, j  # a contact only coal resolves: the caller makes this step's plant
        elif integrator == RK4:  # the plant's own model (a controller's model may be another's)
            rk4(plant_P, plant_T, q, dq, applied, plant_friction, h, substeps, state)
        else:
            semi_implicit_euler(plant_P, plant_T, q, dq, applied, plant_friction, h, substeps, state)
        total = 0.0
        for c in range(n):
            q[c], dq[c] = state[0, c], state[1, c]
            total += q[c] + dq[c]
        if not math.isfinite(total):
            return STATE, j
    return OK, stop


@njit(cache=True, error_model="numpy")
def true_rows(models: tuple, geometry: tuple, work: tuple, movers: tuple, logs: tuple, kinematics: tuple,
              start: int, stop: int, resume: bool) -> tuple[int, int, int]:  # fmt: skip
    """The true world of rows ``start`` .. ``stop − 1`` of a sensed run's log, after :func:`run_steps` wrote them
    (the controller's distances are then the sensor's): each row's q placed (the kinematics of ``models``' P and T
    into ``kinematics``' oR, op, S), the obstacles where ``movers``' row puts them (their true motion), and the
    distances (:func:`~pinavoid.distance._pairs.critical_points` on the true world's tables ``geometry`` and
    workspace ``work``) into the log's clearance and self-clearance columns, critical pairs and distances, as the
    per-step loop's ``true_distances``. Returns (status, row, count): (OK, ``stop``, 0); (:data:`COAL_PAIRS`, the
    row, 0): the caller writes coal's pairs of ``work``'s ``need`` and calls again from that row with ``resume``;
    (:data:`WIDEN`, the row, the count of its points): the log needs more columns.

    ``logs``: the simulator's arrays q, the critical pairs and distances, the scalars (:data:`SCALARS`)."""
    P, T = models
    log_q, log_pairs, log_critical, scalars = logs
    oR, op, S = kinematics
    G, ends, poses = geometry[0], work[0], work[1]
    width = log_pairs.shape[1]
    for j in range(start, stop):
        resumed = resume and j == start  # the row's geometries are placed, coal's pairs added
        if not resumed:
            _kinematics(P, T, log_q[j], oR, op, S)
            place_all(G, oR, op, ends, poses, movers, j)
        status, best_o, best_s, points, critical = critical_points(geometry, work, movers, S, j, resumed, width)
        if status != OK:
            return status, j, points[0]
        k, distances = points[0], points[2]
        for c in range(k):
            log_pairs[j, c] = critical[c]
            log_critical[j, c] = distances[c]
        scalars[j, CLEARANCE], scalars[j, SELF_CLEARANCE] = best_o, best_s
    return OK, stop, 0
