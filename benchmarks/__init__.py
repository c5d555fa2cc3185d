"""
The project's benchmarks, run from the repository root as modules: ``python -m benchmarks.<group>.<name> [ARGS]``.

- ``benchmarks.runners``: scripts that train, time or diagnose teams and write result files to ``benchmarks/results/``;
- ``benchmarks.references``: scripted and privileged references that play the runners' evaluation episodes;
- ``benchmarks.reports``: scripts that read result files and write tables, merged reports and the result pages;
- ``benchmarks.common``: what several of them share (provenance, task and method settings, learning curves, paths).

Before 2026-12-24 the scripts were run by path: ``python benchmarks/<name>.py`` is now
``python -m benchmarks.<group>.<name>`` with the same arguments.
"""
