"""Where the network lags the exact QP: a portable scenario run with the network, DAQP solving every step's QP on
the network's own states beside it.

    python scripts/network_lag.py crossing-sphere --foreign --trace 2.0 3.2
    python scripts/network_lag.py sweeping-bar                      # the seven-joint arm
    python scripts/network_lag.py crossing-sphere --foreign --tracking-rate 1 --tracking-bound 50 --obstacle-step 1
    python scripts/network_lag.py crossing-sphere --foreign --exact --trace 2.1 2.9   # DAQP's own run

Prints the run's tip error after 1 s, its clearance and contact steps. ``--trace T0 T1`` adds, per 50 ms from T0
to T1 [s]: the tip error; the tracking residual of DAQP's answer and of the network's on the same QP [m/s^2] (DAQP
relaxes tracking only where the QP is infeasible: there the rows block the path for the one-step QP); the largest
tracking and obstacle multipliers; the worst obstacle-row violation of the network's answer [m/s^2]. The network's
settings (``--eps``, ``--substeps``, ``--tracking-rate``, ``--tracking-bound``, ``--obstacle-step``) default to the
``rnn`` solver's on an MJCF arm (``controller.params.GENERIC_NETWORK``; the third line above runs the paper's).
``--exact`` runs DAQP itself instead (its own states; the network's columns then repeat DAQP's, multipliers 0).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # arm_scenarios (the arm options)


def main(argv=None) -> int:
    from arm_scenarios import add_arm_options, chosen_arm

    from armsim.controller import Params
    from armsim.controller.errors import ArmSimError
    from armsim.controller.params import generic_arm_params
    from armsim.controller.solvers import DAQPSolver, NeuralDynamicsSolver
    from armsim.sim.portable import PORTABLE, simulate

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", choices=tuple(PORTABLE))
    add_arm_options(parser)
    defaults = generic_arm_params()
    parser.add_argument("--eps", type=float, default=defaults.eps, help="network time constant [s]")
    parser.add_argument("--substeps", type=int, default=defaults.rnn_substeps)
    parser.add_argument("--tracking-rate", type=float, default=defaults.rnn_tracking_rate,
                        help="tracking multipliers' rate (x 1/eps)")
    parser.add_argument("--tracking-bound", type=float, default=defaults.rnn_tracking_bound,
                        help="box on the tracking multipliers")
    parser.add_argument("--obstacle-step", type=float, default=defaults.rnn_obstacle_step,
                        help="scale of the obstacle rows' residual in their multipliers' projection")
    parser.add_argument("--exact", action="store_true", help="run DAQP itself, not the network")
    parser.add_argument("--trace", nargs=2, type=float, metavar=("T0", "T1"), help="a table from T0 to T1 [s]")
    args = parser.parse_args(argv)
    scratch = Path(tempfile.mkdtemp(prefix="armsim_network_lag_"))  # the foreign-style arm's MJCF, if asked
    arm = chosen_arm(args, scratch)
    if arm is None:
        shutil.rmtree(scratch, ignore_errors=True)
        return 2
    model, ee = arm
    trace = []

    class Shadowed(NeuralDynamicsSolver):
        def solve_into(self, ws):
            qp = ws.qp
            exact = self.exact.solve(qp)
            super().solve_into(ws)
            rows = qp.G @ ws.x - qp.h if qp.h.size else np.zeros(1)
            trace.append((exact.tracking_residual, float(np.linalg.norm(qp.A @ ws.x - qp.b, np.inf)),
                          float(np.abs(self.lam1).max()), float(self.lam2.max()) if self.lam2.size else 0.0,
                          max(float(rows.max()), 0.0)))

    class Traced(DAQPSolver):
        def solve_into(self, ws):
            super().solve_into(ws)
            qp = ws.qp
            rows = qp.G @ ws.x - qp.h if qp.h.size else np.zeros(1)
            residual = float(np.linalg.norm(qp.A @ ws.x - qp.b, np.inf))
            trace.append((residual, residual, 0.0, 0.0, max(float(rows.max()), 0.0)))

    params = Params()
    try:
        if args.exact:
            solver, name = Traced(relax_weight=params.relax_weight), "qp"
        else:
            solver, name = Shadowed(dt=params.dt, eps=args.eps, substeps=args.substeps,
                                    tracking_bound=args.tracking_bound, tracking_priority=args.tracking_rate,
                                    obstacle_step=args.obstacle_step), "rnn"
            solver.exact = DAQPSolver(relax_weight=params.relax_weight)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            run = simulate(args.scenario, model, ee, name, solver_object=solver)
    except ArmSimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    s, a = run.summary, run.arrays
    who = ("DAQP" if args.exact else f"network eps {args.eps:g} s, {args.substeps} sub-steps, tracking rate "
           f"{solver.tracking_priority:g}, bound {args.tracking_bound:g}, obstacle step {args.obstacle_step:g}")
    print(f"{args.scenario} on {'the foreign-style arm' if args.foreign else model} ({ee}), {who}: tip error after 1 s "
          f"{1000 * s['max_tracking_error_after_1s']:.2f} mm, clearance {s['min_distance']:.4f} m "
          f"(d = {s['safety_distance']:g}), {s['contact_steps']} contact steps")
    if args.trace:
        t, values = a["t"], np.array(trace)
        error = np.linalg.norm(a["tip"] - a["tip_des"], axis=1)
        print("| t [s] | tip error | DAQP's tracking residual | network's | max lam1 | max lam2 | row violation |")
        print("|---|---|---|---|---|---|---|")
        for start in np.arange(args.trace[0], args.trace[1], 0.05):
            w = (t >= start - 1e-9) & (t < start + 0.05 - 1e-9)
            if w.any():
                v = values[w[:len(values)]].max(axis=0)
                print(f"| {start:.2f} | {1000 * error[w].max():.2f} mm | {v[0]:.3f} | {v[1]:.3f} | {v[2]:.1f} | "
                      f"{v[3]:.1f} | {v[4]:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
