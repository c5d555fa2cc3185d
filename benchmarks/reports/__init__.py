"""Scripts that read result files and write tables, merged reports and pages: ``python -m benchmarks.reports.<name>``."""
