"""Analysis that produces published numbers, run as ``python -m fpo_ref.analysis COMMAND``.

* :mod:`fpo_ref.analysis.stats`: the last-10% score of a run, mean ± sample standard deviation,
  Student t interval, Welch's t test (the one implementation; :mod:`fpo_ref.deep.report` uses it);
* :mod:`fpo_ref.analysis.verdict`: whether a cell reproduces the paper's Table 2 cell;
  :mod:`fpo_ref.analysis.verdict_table` applies it to a report's ``table.csv`` (``verdict``);
* :mod:`fpo_ref.analysis.table2`, :mod:`fpo_ref.analysis.ablation`: our Table 2 and Figure 6, and the
  ablation's table (``table2``, ``ablation``);
* :mod:`fpo_ref.analysis.seeds`: per-seed scores and Welch tests between columns (``seeds``);
* :mod:`fpo_ref.analysis.progress`: the progress table and the means over blocks of epochs
  (``progress``, ``blocks``);
* :mod:`fpo_ref.analysis.probes`: probes of trained runs (``probe region|snapshots|violations|episodes``);
* :mod:`fpo_ref.analysis.omnisafe`: OmniSafe 0.5.0's run folders converted, and the comparison
  (``omnisafe-convert``, ``omnisafe-compare``).

``stats`` and ``verdict`` import nothing from :mod:`fpo_ref.deep`; the others read run folders with
:func:`fpo_ref.deep.report.load_run` and trained agents with :func:`fpo_ref.deep.train.load_trained_agent`.
"""
