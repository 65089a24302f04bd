"""The QP's pieces, one module per term: tracking, obstacle barriers, joint bounds, bi-criteria objective."""

from armsim.controller.terms.bicriteria import bicriteria_objective
from armsim.controller.terms.joint_bounds import acceleration_bounds
from armsim.controller.terms.obstacle import obstacle_rows
from armsim.controller.terms.tracking import tracking_rows

__all__ = ["acceleration_bounds", "bicriteria_objective", "obstacle_rows", "tracking_rows"]
