"""Reporting: tables, figures and the written reports.

The paper's numbers are in :mod:`study.experiments.paper_values` (below this layer).

- :mod:`~study.reporting.tables`: the paper's tables from a study result;
- :mod:`~study.reporting.report`: ``report.md`` and ``summary.json`` of ``reproduce``;
- :mod:`~study.reporting.figures`: the figures;
- :mod:`~study.reporting.calibration_report`: one calibration, as ``calibrate`` prints it;
- :mod:`~study.reporting.montecarlo_report`: Monte-Carlo plots and ``summary.md``.
"""
