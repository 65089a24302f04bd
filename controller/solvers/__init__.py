"""Solvers of the acceleration QP behind one interface, and a registry to make them by name."""

from __future__ import annotations

from armsim.controller.errors import SolverNotFoundError
from armsim.controller.params import Params
from armsim.controller.solvers.base import Duals, Solver, SolverResult, kkt_residuals, residuals
from armsim.controller.solvers.neural_dynamics import NeuralDynamicsSolver
from armsim.controller.solvers.pseudo_inverse import PseudoInverseSolver
from armsim.controller.solvers.qpsolvers_ import DAQPSolver, QPSolver, installed_qp_solvers

#: Solver kinds accepted by :func:`make_solver` (``--solver`` on the command line): ``rnn`` the neural dynamics
#: as this project runs them (bounded tracking multipliers, faster obstacle multipliers, docs/safety.md),
#: ``rnn-paper`` the paper's own network (unbounded, one rate for all multipliers, finely integrated), ``qp`` exact,
#: ``pinv`` the pseudo-inverse baseline.
SOLVER_KINDS = ("rnn", "rnn-paper", "qp", "pinv")

#: The exact QP backend used when none is named: DAQP, a dependency of the project, and the fastest of the
#: installed backends in ``armsim bench`` (OSQP, the cross-check, is about a hundred times slower per step).
DEFAULT_QP_SOLVER = "daqp"

#: Solver kinds that solve the tracking rows alone: they keep neither the obstacle rows nor the joint bounds.
TRACKING_ONLY_SOLVERS = ("pinv",)

#: Sub-steps of the paper's network per 1 ms control step (``rnn-paper``): fine enough that its results no longer
#: change with more, so it stands for the paper's continuous-time dynamics.
PAPER_NETWORK_SUBSTEPS = 16


def make_solver(kind: str, params: Params, qp_solver: str | None = None) -> Solver:
    """A solver by kind (see :data:`SOLVER_KINDS`); ``qp_solver`` is the qpsolvers backend of ``qp`` (default
    :data:`DEFAULT_QP_SOLVER`)."""
    if kind == "rnn":
        return NeuralDynamicsSolver(dt=params.dt, eps=params.eps, substeps=params.rnn_substeps,
                                    tracking_bound=params.rnn_tracking_bound,
                                    tracking_priority=params.rnn_tracking_rate,
                                    obstacle_step=params.rnn_obstacle_step)
    if kind == "rnn-paper":
        return NeuralDynamicsSolver(dt=params.dt, eps=params.eps, substeps=PAPER_NETWORK_SUBSTEPS,
                                    tracking_bound=float("inf"), obstacle_priority=1.0, tracking_priority=1.0)
    if kind == "qp":
        qp_solver = qp_solver or DEFAULT_QP_SOLVER
        if qp_solver == "daqp" and "daqp" in installed_qp_solvers():
            return DAQPSolver(relax_weight=params.relax_weight)
        return QPSolver(qp_solver, relax_weight=params.relax_weight)
    if kind == "pinv":
        return PseudoInverseSolver()
    raise SolverNotFoundError(f"unknown solver {kind!r}; valid: {', '.join(SOLVER_KINDS)}")


__all__ = ["DEFAULT_QP_SOLVER", "PAPER_NETWORK_SUBSTEPS", "SOLVER_KINDS", "TRACKING_ONLY_SOLVERS", "DAQPSolver",
           "NeuralDynamicsSolver", "PseudoInverseSolver", "QPSolver", "Solver", "SolverResult",
           "installed_qp_solvers", "make_solver", "residuals", "Duals", "kkt_residuals"]
