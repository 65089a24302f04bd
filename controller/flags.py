"""The solver's verdict as the compiled paths write it: a float array laid out as :data:`RESULT_FIELDS`, whose
``status`` field holds a code of :data:`STATUS_CODES`.

Kernels index it by these names (numba reads module-level integers as constants), never by bare numbers.
"""

#: Solver status names, in the order of their codes (the log's ``solver_status``).
STATUS_CODES = ("optimal", "relaxed", "infeasible", "settling", "failed")
OPTIMAL, RELAXED, INFEASIBLE, SETTLING, FAILED = range(len(STATUS_CODES))

#: Fields of the verdict array, in order: the status code, three flags as 0/1, two residuals [m/s^2].
RESULT_FIELDS = ("status", "relaxed", "infeasible", "failed", "tracking_residual", "obstacle_violation")
STATUS, IS_RELAXED, IS_INFEASIBLE, IS_FAILED, TRACKING_RESIDUAL, OBSTACLE_VIOLATION = range(len(RESULT_FIELDS))
