"""Turning raw torques into answers: the run report, limit checks, torque decomposition, residuals
against measured effort, and a friction fit.

Everything here streams: :class:`ReportAccumulator` and :class:`FrictionFit` are run observers
(``on_chunk(chunk)`` then ``finish(summary)``, see :mod:`rnecli.run`) that keep O(dof) state, and the
decomposition and residual are extra output series computed chunk by chunk. SI units throughout
(τ in N·m or N, q̇ in rad/s or m/s). The public face of:

* :mod:`.report` — the report dataclasses, their JSON form (schema ``rnecli.report/1``) and tables;
* :mod:`.accumulate` — :class:`ReportAccumulator`, and the definition of every figure of the report;
* :mod:`.components` — the gravity/inertial/Coriolis/friction/external decomposition, the residual;
* :mod:`.friction` — :class:`FrictionFit` and its ``--params`` TOML;
* :mod:`.progress` — the progress bar on standard error.
"""

from __future__ import annotations

from .accumulate import GAP_FACTOR, ReportAccumulator
from .components import COMPONENTS, component_series, residual_series, torque_component
from .friction import FrictionFit, fit_warnings, friction_toml
from .progress import ProgressObserver, estimate_rows, estimate_samples
from .report import (SCHEMA, SCHEMA_FILE, FrictionFitResult, JointReport, Report, ResidualReport, Violation,
                     violation_line)

__all__ = ["COMPONENTS", "GAP_FACTOR", "SCHEMA", "SCHEMA_FILE", "FrictionFit", "FrictionFitResult", "JointReport",
           "ProgressObserver", "Report", "ReportAccumulator", "ResidualReport", "Violation", "component_series",
           "estimate_rows", "estimate_samples", "fit_warnings", "friction_toml", "residual_series", "torque_component",
           "violation_line"]
