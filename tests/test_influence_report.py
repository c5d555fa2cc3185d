"""The influence results page is what its result files say (``benchmarks/influence_report.py``)."""

from helpers import benchmark_module


def test_the_committed_page_is_regenerated_from_the_result_files():
    with benchmark_module("influence_report") as report:
        assert report.PAGE.read_text() == report.page(), "run python benchmarks/influence_report.py"


def test_the_sign_flip_test_is_exact():
    with benchmark_module("influence_report") as report:
        assert report.one_sided_p([1.0, 2.0, 3.0]) == 1 / 8  # only the observed signs reach the observed mean
        assert report.one_sided_p([1.0, -1.0]) == 3 / 4
