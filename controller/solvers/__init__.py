"""Solvers of the acceleration QP behind one interface, and a registry to make them by name."""

from __future__ import annotations

from armsim.controller.errors import SolverNotFoundError
from armsim.controller.params import Params
from armsim.controller.solvers.base import Solver, SolverResult, residuals
from armsim.controller.solvers.neural_dynamics import NeuralDynamicsSolver
from armsim.controller.solvers.pseudo_inverse import PseudoInverseSolver
from armsim.controller.solvers.qpsolvers_ import DAQPSolver, QPSolver, installed_qp_solvers

#: Solver kinds accepted by :func:`make_solver` (``--solver`` on the command line).
SOLVER_KINDS = ("rnn", "qp", "pinv")


def make_solver(kind: str, params: Params, qp_solver: str = "osqp") -> Solver:
    """A solver by kind: ``rnn`` (neural dynamics), ``qp`` (qpsolvers backend ``qp_solver``), ``pinv``."""
    if kind == "rnn":
        return NeuralDynamicsSolver(dt=params.dt, eps=params.eps, substeps=params.rnn_substeps)
    if kind == "qp":
        if qp_solver == "daqp" and "daqp" in installed_qp_solvers():
            return DAQPSolver(relax_weight=params.relax_weight)
        return QPSolver(qp_solver, relax_weight=params.relax_weight)
    if kind == "pinv":
        return PseudoInverseSolver()
    raise SolverNotFoundError(f"unknown solver {kind!r}; valid: {', '.join(SOLVER_KINDS)}")


__all__ = ["SOLVER_KINDS", "DAQPSolver", "NeuralDynamicsSolver", "PseudoInverseSolver", "QPSolver", "Solver",
           "SolverResult", "installed_qp_solvers", "make_solver", "residuals"]
