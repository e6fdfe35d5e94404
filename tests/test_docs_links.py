"""Every relative link of README.md, docs/ and results/ points at a file or folder of the
repository, and every repository path those pages name in code (`scripts/...`, `results/...`,
`configs/...`, ...) exists; a path given as `<commit>:<path>` exists in that commit."""

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
CODE_SPAN = re.compile(r"`([^`\n]+)`")
# The top-level folders of the repository whose paths the pages name.
PREFIXES = ("scripts/", "results/", "configs/", "lerobot_drail/", "lerobot_policy_drail/", "docs/", "tests/")
PREFIXES += ("datasets_cards/",)
REVISION = re.compile(r"^([0-9a-f]{7,40}):(\S+)$")
# Flags whose value is a file the command writes (it need not exist yet, its folder must).
OUTPUT_FLAGS = {"--out", "--output", "--out_dir", "--output_dir", "--output_root", "--json"}
# Prefixes that a page uses for another repository's files: the protocol audit's "original"
# column names NVlabs/DRAIL's run configs (`configs/push/1.50/20311/`), not ours.
OTHER_REPOSITORY = {"docs/protocol-audit.md": ("configs/",)}


def _pages() -> list[Path]:
    return [
        ROOT / "README.md",
        *sorted((ROOT / "docs").rglob("*.md")),
        *sorted((ROOT / "results").rglob("*.md")),
    ]


def _split(page: Path) -> tuple[list[str], list[str]]:
    """The page's link targets outside code blocks, and its code: inline spans and fenced lines."""
    in_code, links, code = False, [], []
    for line in page.read_text().splitlines():
        if line.lstrip().startswith("```"):
            in_code = not in_code
        elif in_code:
            code.append(line)
        else:
            links += LINK.findall(line)
            code += CODE_SPAN.findall(line)
    return links, code


def _tokens(code: str) -> list[tuple[str, bool]]:
    """(token, is the value of an output flag) for each word of a piece of code."""
    out, previous = [], ""
    for word in code.split():
        flag, _, value = word.partition("=") if word.startswith("--") else ("", "", word)
        if flag and not value:
            flag, value = "", word
        is_output = (flag or previous) in OUTPUT_FLAGS
        previous = word
        for expanded in _expand(value):
            out += [(token, is_output) for token in re.split(r"[\"'(),;|]", expanded)]
    return out


def _expand(token: str) -> list[str]:
    """`results/x.{md,json}` -> both paths."""
    match = re.search(r"\{([^{}]*)\}", token)
    if not match:
        return [token]
    return [
        p
        for alt in match.group(1).split(",")
        for p in _expand(token[: match.start()] + alt + token[match.end() :])
    ]


def _exists(path: str, is_output: bool) -> bool:
    target = ROOT / path
    if "*" in path:
        return any(ROOT.glob(path))
    if target.exists() or any(target.parent.glob(target.name + ".*")):
        return True  # the path itself, or the stem of the files a command wrote (`--out results/x/report`)
    return is_output and target.parent.is_dir()


def _git_has(revision: str, path: str) -> bool | None:
    """Whether `path` exists in commit `revision`; None where this checkout cannot tell."""
    git = ["git", "-C", str(ROOT), "cat-file", "-e"]
    try:
        if subprocess.run([*git, f"{revision}^{{commit}}"], capture_output=True).returncode != 0:
            return None  # not a git checkout, or a shallow one without that commit
        return subprocess.run([*git, f"{revision}:{path.rstrip('/')}"], capture_output=True).returncode == 0
    except FileNotFoundError:
        return None


def _named_paths(code: list[str], skip: tuple[str, ...] = ()) -> list[tuple[str, bool]]:
    named = []
    for piece in code:
        for token, is_output in _tokens(piece):
            token = token.rstrip(".,:;")
            token = re.sub(r"::\S*$", "", token)  # a test's node id
            token = re.sub(r":\d+(-\d+)?(,\d+(-\d+)?)*$", "", token)  # line numbers
            if any(c in token for c in "<>${}") or not token or token.startswith(skip):
                continue
            if token.startswith("lerobot_drail/") and not re.search(
                r"(\.(py|cpp|json|yaml|md|safetensors)|/)$", token
            ):
                continue  # a Hub repo id (`lerobot_drail/maze_expert`), not a module or folder
            if REVISION.match(token) or token.startswith(PREFIXES):
                named.append((token, is_output))
    return named


def test_relative_links_resolve():
    broken = []
    for page in _pages():
        for link in _split(page)[0]:
            if re.match(r"^[a-z]+:", link) or link.startswith("#"):
                continue  # web addresses and anchors within the page
            target = (page.parent / link.split("#", 1)[0]).resolve()
            if not target.exists():
                broken.append(f"{page.relative_to(ROOT)}: {link}")
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_named_repository_paths_exist():
    missing = []
    for page in _pages():
        name = page.relative_to(ROOT).as_posix()
        for token, is_output in _named_paths(_split(page)[1], OTHER_REPOSITORY.get(name, ())):
            if not REVISION.match(token) and not _exists(token, is_output):
                missing.append(f"{name}: {token}")
    assert not missing, "paths that do not exist (renamed or removed?):\n" + "\n".join(sorted(set(missing)))


def test_paths_at_past_commits_exist():
    """`<commit>:<path>` names a file as it was in that commit (a removed script, a deleted report)."""
    checked, missing = 0, []
    for page in _pages():
        for token, _ in _named_paths(_split(page)[1]):
            match = REVISION.match(token)
            if match:
                found = _git_has(*match.groups())
                checked += found is not None
                if found is False:
                    missing.append(f"{page.relative_to(ROOT)}: {token}")
    if not checked:
        pytest.skip("no git history to check `<commit>:<path>` references against")
    assert not missing, "no such file in that commit:\n" + "\n".join(missing)


@pytest.mark.parametrize(
    ("code", "expected"),
    [
        (
            "python scripts/bench/throughput.py --out results/throughput/report",
            ["scripts/bench/throughput.py", "results/throughput/report"],
        ),
        ("--config_path=configs/maze/drail.yaml --resume=true", ["configs/maze/drail.yaml"]),
        ("`tests/test_vision.py::test_unet`", ["tests/test_vision.py"]),
        ("configs/<task>/<method>.yaml outputs/x --repo_id=lerobot_drail/maze_expert", []),
        (
            "python x.py  # -> results/expert_car_racing/report.{md,json}",
            ["results/expert_car_racing/report.md", "results/expert_car_racing/report.json"],
        ),
        ("git show 0812e49:scripts/bench/comparison.py", ["0812e49:scripts/bench/comparison.py"]),
    ],
)
def test_the_path_extraction(code, expected):
    assert [token for token, _ in _named_paths([code.strip("`")])] == expected
