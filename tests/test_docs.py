"""The documentation cannot go stale: the key reference is the schemas' own, the site builds strictly,
every page is reachable from the README, and the README stays short.

Oracles: the generator run now against the committed page (any schema change without the page
fails); MkDocs in strict mode (a broken link, a missing page or a docstring mkdocstrings cannot
render fails the build); the README's links against the files in docs/.
"""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_key_reference_is_generated_from_the_schemas():
    from flightmfsmc.keyref import reference_markdown

    page = ROOT / "docs" / "reference" / "keys.md"
    assert page.read_text() == reference_markdown(), "stale: run `flightmfsmc keys --out docs/reference/keys.md`"


def test_key_reference_lists_keys_the_loaders_accept():
    """A sample of rows against the schemas directly (a second reading): defaults and bounds as validated."""
    from flightmfsmc.scenario import RUN_SCHEMA
    from flightmfsmc.zero_tuning import ZT_SCHEMA

    page = (ROOT / "docs" / "reference" / "keys.md").read_text()
    assert f"| `run.dt_s` | number, > 0 | `{RUN_SCHEMA['dt_s'].default!r}` |" in page
    assert f"| `controller.zero_tuning.lambda_per_bandwidth` | number, > 0 | " \
           f"`{ZT_SCHEMA['lambda_per_bandwidth'].default!r}` |" in page
    assert "| `channels.<name>.command.coordination` | string: `none`, `turn`, `sideslip` |" in page


def test_readme_is_short_and_links_every_page():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.encode()) <= 15 * 1024
    linked = {m.split("#")[0] for m in re.findall(r"\]\((docs/[^)\s]+\.md(?:#[^)]*)?)\)", readme)}
    pages = {str(p.relative_to(ROOT)) for p in (ROOT / "docs").rglob("*.md")} - {"docs/index.md"}
    assert pages <= linked, sorted(pages - linked)
    for link in linked:
        assert (ROOT / link).is_file(), link


def test_the_site_builds_strictly(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-f", str(ROOT / "mkdocs.yml"),
                        "-d", str(tmp_path / "site")], capture_output=True, text=True, cwd=ROOT,
                       env=dict(os.environ, NO_MKDOCS_2_WARNING="1"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "site" / "api" / "index.html").read_text().count("run_scenario") >= 2
