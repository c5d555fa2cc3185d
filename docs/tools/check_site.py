"""
Open pages of the built documentation site in headless Chromium and check that each renders its title and a table
(``make docs-check``).

    python docs/tools/check_site.py docs/_build/html

Each page is loaded from the build folder by ``chromium --headless --dump-dom`` (the DOM after the browser ran the
page, scripts and theme included); a page passes when its ``<title>`` and first ``<h1>`` hold the expected title and
the DOM holds a ``<table>``.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

PAGES = {  # page: words its title and heading hold
    "index.html": "sb3_fdmarl",
    "method.html": "The method",
    "results.html": "Results",
    "notebooks/results_tables.html": "Results tables",  # a notebook executed at build time
}
BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def browser() -> str:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    sys.exit(f"no headless browser found (tried {', '.join(BROWSERS)}): install Debian's chromium package")


def rendered(page: Path, executable: str) -> str:
    with tempfile.TemporaryDirectory() as profile:
        result = subprocess.run(
            [
                executable,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                f"--user-data-dir={profile}",
                "--dump-dom",
                page.resolve().as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
    if result.returncode != 0:
        raise RuntimeError(f"{executable} exited with {result.returncode} on {page}: {result.stderr.strip()[-500:]}")
    return result.stdout


def problems(dom: str, title: str) -> list[str]:
    found = []
    page_title = re.search(r"<title>(.*?)</title>", dom, re.S)
    if not page_title or title not in page_title.group(1):
        found.append(f"title {page_title.group(1).strip() if page_title else None!r} does not hold {title!r}")
    heading = re.search(r"<h1[^>]*>(.*?)</h1>", dom, re.S)
    if not heading or title not in re.sub(r"<[^>]+>", "", heading.group(1)):
        found.append(f"no <h1> holding {title!r}")
    if "<table" not in dom:
        found.append("no table rendered")
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("build", type=Path, help="the HTML build folder")
    args = parser.parse_args()
    executable = browser()
    failed = False
    for name, title in PAGES.items():
        page = args.build / name
        if not page.exists():
            print(f"{name}: not built")
            failed = True
            continue
        issues = problems(rendered(page, executable), title)
        print(f"{name}: {'ok' if not issues else '; '.join(issues)}")
        failed = failed or bool(issues)
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
