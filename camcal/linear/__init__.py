"""Closed-form estimators that seed the optimiser."""

from camcal.linear.dlt import compose_projection

__all__ = ["compose_projection"]
