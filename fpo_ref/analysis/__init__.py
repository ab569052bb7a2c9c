"""Analysis that produces published numbers: statistics over seeds, verdicts, the Table 2 reproduction.

* :mod:`fpo_ref.analysis.stats`: mean ± sample standard deviation, Student t interval, Welch's t test;
* :mod:`fpo_ref.analysis.verdict`: whether a cell reproduces the paper's Table 2 cell;
* :mod:`fpo_ref.analysis.table2`: our Table 2 and Figure 6 from run folders, run as
  ``python -m fpo_ref.analysis table2 [--out DIR] SOURCE_DIR...``.

``stats`` and ``verdict`` import nothing from :mod:`fpo_ref.deep`; ``table2`` reads run folders with
:mod:`fpo_ref.deep.report`.
"""
