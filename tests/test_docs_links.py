"""Every relative link of README.md and docs/ points at a file or folder of the repository."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def _pages() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def _links(page: Path) -> list[str]:
    text, in_code, links = page.read_text(), False, []
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            in_code = not in_code
        elif not in_code:
            links += LINK.findall(line)
    return links


def test_relative_links_resolve():
    broken = []
    for page in _pages():
        for link in _links(page):
            if re.match(r"^[a-z]+:", link) or link.startswith("#"):
                continue  # web addresses and anchors within the page
            target = (page.parent / link.split("#", 1)[0]).resolve()
            if not target.exists():
                broken.append(f"{page.relative_to(ROOT)}: {link}")
    assert not broken, "broken links:\n" + "\n".join(broken)
