"""The report's comparison (``python -m orchestrator compare``): runs, tables, figures, report.

Modules
-------
``orders``       the guidance orders compared: named selections of :data:`fmus.guidance.law.ORDERS`
``runs``         one co-simulation per method through the master, in worker processes
``rundata``      a recorded run (summary.json + CSV) read into table rows and figure traces
``case``         the scenario's case as numbers (SSP resolution and units as the FMUs get them); the shooting solve
``multipliers``  open-loop multipliers of chapters 5, 6, 8 and the shooting costates (Table 8.1)
``tables``       Tables 7.1, 7.2, 8.1, 8.2 with the report's values
``figures``      the PNG figures
``report``       report.md
``pipeline``     :func:`compare`: the whole comparison, and its command line
"""
from orchestrator.comparison.pipeline import (CompareResult, add_arguments, build_tables, compare, guidance_orders, main,
                                             write_outputs)

__all__ = ["CompareResult", "add_arguments", "build_tables", "compare", "guidance_orders", "main", "write_outputs"]
