"""The report stage: what a solve returns, and how it is assembled.

* :mod:`core.report.schema`: the report's pydantic models (the JSON the CLI writes and the
  service returns) and :func:`policy_table`.
* :mod:`core.report.assemble`: builds a :class:`Report` from the fitted model and the solver
  results (every figure and warning a report shows is worded there).
"""

from core.report.schema import (
    REPORT_VERSION,
    ActionInfo,
    CellPolicy,
    CollectMore,
    Convergence,
    CoverageInfo,
    CurvePoint,
    DimInfo,
    ImprovementInfo,
    ModelCheckInfo,
    PolicyValue,
    Report,
    ReportWarning,
    Solution,
    Summary,
    finite,
    policy_table,
    report_warning,
)

__all__ = [
    "REPORT_VERSION",
    "ActionInfo",
    "CellPolicy",
    "CollectMore",
    "Convergence",
    "CoverageInfo",
    "CurvePoint",
    "DimInfo",
    "ImprovementInfo",
    "ModelCheckInfo",
    "PolicyValue",
    "Report",
    "ReportWarning",
    "Solution",
    "Summary",
    "finite",
    "policy_table",
    "report_warning",
]
