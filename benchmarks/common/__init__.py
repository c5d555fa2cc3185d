"""What several benchmark scripts share, and where the repository and its result files are."""

from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[2]
RESULTS_DIR = REPOSITORY / "benchmarks" / "results"
