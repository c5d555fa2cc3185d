"""The site check of ``make docs-check`` fails on a page without its title or a table (no browser needed here)."""

from helpers import benchmark_module


def test_a_page_without_its_title_or_a_table_fails():
    with benchmark_module("check_site", folder="docs/tools") as check:
        good = "<html><head><title>Results — sb3_fdmarl</title></head><body><h1>Results<a>¶</a></h1><table></table>"
        assert check.problems(good, "Results") == []
        assert check.problems(good.replace("<table></table>", ""), "Results") == ["no table rendered"]
        assert len(check.problems("<html><body>Not Found</body></html>", "Results")) == 3
