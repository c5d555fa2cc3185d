"""Scripts that train, time or diagnose teams and write result files: ``python -m benchmarks.runners.<name>``."""
