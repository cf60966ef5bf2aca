"""What every controller term reads and returns: the :class:`StepContext` of one control step, and the two kinds
of terms the priority controller of Eq. 15 sums.

- A :class:`NullSpaceTerm` contributes to the desired null-space velocity φ̇ of Eq. 13 (and its rate φ̈): the
  manipulability gradient (Eq. 17), a posture or joint-range criterion, a velocity strategy's φ̇ (Eq. 14).
- A :class:`TorqueTerm` contributes to τ_o, applied through N̄ᵀ (Eq. 15): the artificial obstacle forces (Eq. 9,
  16), self-collision forces, joint-limit torques.

Each term returns a :class:`TermOutput`; the controller reports every term separately.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from .distance import Proximity
    from .state import RobotState
    from .tasks import Target, TaskTerms


class StepContext(NamedTuple):
    """Everything known at one control step; the controller builds it, the terms read it.

    Attributes:
        t: time [s].
        state: the robot's kinematics and dynamics at (q, q̇).
        proximity: the step's distances and critical points.
        target: the task's reference at ``t``.
        task: the task's error, Jacobian and commanded acceleration at this step (Eq. 12).
    """

    t: float
    state: RobotState
    proximity: Proximity
    target: Target
    task: TaskTerms


class TermOutput(NamedTuple):
    """One term's contribution at one step.

    Attributes:
        value: φ̇ [rad/s] for a null-space term, τ_o [N m] for a torque term, shape (nv,).
        rate: φ̇'s time derivative φ̈ [rad/s²], fed forward in Eq. 13 (null-space terms), shape (nv,); ``None``: 0.
        forces: artificial force on each critical point the term acts on, world frame [N], shape (k, 3); ``None``
            for terms without forces.
        points: indices (into the step's critical points) of the points ``forces`` belong to, shape (k,).
        diagnostics: named scalars of the step (``max_force`` [N], ``max_avoid_speed`` [m/s],
            ``min_singular_value`` [-], ``manipulability`` [-]); see :data:`DIAGNOSTICS`.
    """

    value: np.ndarray
    rate: np.ndarray | None = None
    forces: np.ndarray | None = None
    points: np.ndarray | None = None
    diagnostics: Mapping[str, float] = {}


class PackedTerm(NamedTuple):
    """A built-in term's row of the compiled controller's term table (:mod:`pinavoid.control.step`): its kind's
    code and its parameters, each field at most :data:`TABLE_WIDTH` long (``ints`` one less: the table writes the
    index of the row's memory in its last column).

    Attributes:
        code: which kernel computes it (:data:`MANIPULABILITY` …).
        ints: its integer parameters (a pair kind, a method, flags).
        reals: its scalar parameters (gains [their units]).
        vectors: its per-joint parameters, arrays of shape (nv,) (a gain per joint, a reference, limits).
        memory: what a term that remembers over time carries from step to step (the tactile skin's touches): a
            float64 array of shape (rows, :data:`MEMORY_WIDTH`) that the term owns and its kernel updates in place;
            the table holds that same array (not a copy), so both see the same memory. Row 0 starts with the
            times :data:`LAST_T` and :data:`NEXT_T`. None: the term remembers nothing.
    """

    code: int
    ints: tuple[int, ...] = ()
    reals: tuple[float, ...] = ()
    vectors: tuple[np.ndarray, ...] = ()
    memory: np.ndarray | None = None


#: the codes of the built-in terms' kernels in the compiled controller's term table: the null-space terms
#: (Eq. 17's criterion, posture, joint range, a velocity strategy's φ̇, the tactile skin's φ̇) and the torque
#: terms (joint limits, the force strategy's artificial forces); 0 is no term
MANIPULABILITY, POSTURE, JOINT_RANGE, VELOCITY, JOINT_LIMITS, FORCES, TACTILE = 1, 2, 3, 4, 5, 6, 7
#: the most ints, reals and vectors a packed term has
TABLE_WIDTH = 8
#: the columns of a term's memory; the most terms with a memory in one table
MEMORY_WIDTH, MEMORIES = 16, 2
#: a memory's header (its row 0): the last step's time [s] (NaN: none since the reset), and the next step's time [s]
#: when the compiled step is told it (NaN: one period after the last), which the term's kernel clears
LAST_T, NEXT_T = 0, 2


#: diagnostics a term may report: name -> (unit, how the values of several terms combine)
DIAGNOSTICS: dict[str, tuple[str, str]] = {
    "max_force": ("N", "max"),
    "max_avoid_speed": ("m/s", "max"),
    "min_singular_value": ("-", "min"),
    "manipulability": ("-", "max"),
}


class Term(ABC):
    """A controller term with a ``name`` (unique within a controller, used in results: ``tau_o_<name>``,
    ``phi_dot_<name>``)."""

    name: str = ""

    @abstractmethod
    def compute(self, ctx: StepContext) -> TermOutput:
        """The term's contribution at the step ``ctx``."""

    def reset(self) -> None:  # noqa: B027 - most terms remember nothing
        """Forget what the term remembers over time (a run starts)."""

    def pack(self) -> PackedTerm | None:
        """The term's row of the compiled controller's term table, or None: a term without a kernel (a user's own),
        which the per-step loop computes by :meth:`compute`."""
        return None


class NullSpaceTerm(Term):
    """Contributes to φ̇ (and φ̈) of Eq. 13."""


class TorqueTerm(Term):
    """Contributes to τ_o, applied through N̄ᵀ in Eq. 15."""
