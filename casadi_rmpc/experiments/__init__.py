"""How runs are organized: campaigns over seeds (``montecarlo``: local processes or Dask, a
per-process cache), run folders (``outputs``), declared claims and their checks (``claims``), one
scenario's run (``runner``) and the report over all of them (``report``). Scenario modules are
passed in by the CLI, which is the only module that imports ``casadi_rmpc.scenarios``."""
