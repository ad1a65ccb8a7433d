"""The front page: README.md's numbers are docs/results.md's (one generated copy), it stays a front page,
and every file it sends a reader to exists."""
import re
from pathlib import Path

from fprepro.experiments.report import block_of

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"


def test_readme_block_is_the_one_in_docs_results():
    assert block_of(README.read_text(), "README.md") == block_of((ROOT / "docs" / "results.md").read_text()), \
        "README's results block differs from docs/results.md: run python -m fprepro report"


def test_readme_is_a_front_page():
    assert len(README.read_text().splitlines()) <= 160


def test_every_local_link_of_readme_and_docs_exists():
    for page in [README, *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+)[^)]*\)", page.read_text()):
            if "://" in target:
                continue
            assert (page.parent / target).exists(), f"{page.name} links to a missing {target}"


def test_the_readme_names_no_commit():
    """Measurements and their commits live in docs/results.md; the front page quotes the block without one."""
    text = (ROOT / "README.md").read_text()
    assert not re.search(r"\bcommit [0-9a-f]{7,40}\b|\b[0-9a-f]{10,40}\b", text), "README names a commit"
