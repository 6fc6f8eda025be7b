"""The docs' house rules (docs/architecture.md, "Where the docs live"): a short README, reference pages
without run history, and relative links that resolve."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = sorted((ROOT / "docs" / "reference").glob("*.md"))

MONTHS = "January|February|March|April|May|June|July|August|September|October|November|December"
# What a reference page must not hold: it says what a command does, not when, on what or with which
# seeds it was measured. Those lines belong on a dated docs/log page (links to one are fine).
FORBIDDEN = {
    "date": re.compile(rf"\b\d{{4}}-\d{{2}}-\d{{2}}\b|\b(?:{MONTHS})\s+\d{{4}}\b|\b\d{{1,2}}\s+(?:{MONTHS})\b"),
    # two or more seeds ("seeds 0, 1, 2", "seeds 1000–1004", "seed 3 and 4"), a seed given as an
    # attribution "(seed 3)", or "seed=3" in prose; not a flag (`--seed=0`), a keyword argument
    # (`reset(seed=0)`, `f(x, seed=0)`) or a protocol's start ("from seed 900,000 + i").
    "seed list": re.compile(
        r"\bseeds?\s*[=:]?\s*(?:\d{1,3}(?:,\d{3})+(?!\d)|\d+)"
        r"(?:,\s+|\s*[–—/-]\s*|\s+(?:and|to|or)\s+)\d"
        r"|(?<![\w.])\(\s*seeds?\s*[=:]?\s*\d"
        r"|(?<![-\w(])(?<!, )seed=\d", re.IGNORECASE),
    # a commit id: 7-40 lowercase hex with both a letter and a digit, standing alone (not inside a
    # file name such as resnet18-f37072fd.pth, a path or a longer word)
    "commit id": re.compile(r"(?<![\w./-])(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}(?![\w/-]|\.\w)"),
    "machine": re.compile(r"\b(?:EPYC|Xeon|Ryzen|Threadripper|H100|H200|A100|V100|RTX\s?\d{4})\b"
                          r"|\b\d+-core\b|\bthis machine\b", re.IGNORECASE),
}
LINK_TARGET = re.compile(r"\]\([^)]*\)")


def violations(text: str) -> list[str]:
    """`kind: 'match' in line N` for every forbidden match, link targets `](...)` left out."""
    found = []
    for number, line in enumerate(text.splitlines(), 1):
        prose = LINK_TARGET.sub("]()", line)
        for kind, pattern in FORBIDDEN.items():
            found += [f"{kind}: {m.group(0)!r} in line {number}" for m in pattern.finditer(prose)]
    return found


def test_readme_is_short():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 100, f"README.md has {len(lines)} lines; figures and history go to docs/"


@pytest.mark.parametrize("page", REFERENCE, ids=[p.name for p in REFERENCE])
def test_reference_page_has_no_run_history(page):
    found = violations(page.read_text())
    assert not found, f"{page.relative_to(ROOT)}: move these lines to a docs/log page: " + "; ".join(found)


@pytest.mark.parametrize(("text", "kind"), [
    ("measured on 2026-12-22", "date"), ("in December 2026", "date"), ("on 16 December", "date"),
    ("over seeds 0, 1, 2", "seed list"), ("seeds 1000–1004", "seed list"), ("ΔPSNR 1.5 (seed 3)", "seed list"),
    ("run with seed=3", "seed list"), ("seeds 1000 and 1001", "seed list"),
    ("at 537902f", "commit id"), ("commit `e23578b`", "commit id"),
    ("on the AMD EPYC", "machine"), ("an Intel Xeon", "machine"), ("on an H100", "machine"),
    ("on a 2-core box", "machine"), ("on this machine", "machine"),
])
def test_the_rules_catch(text, kind):
    assert any(v.startswith(kind) for v in violations(text)), text


@pytest.mark.parametrize("text", [
    "put `resnet18-f37072fd.pth` in `$TORCH_HOME/hub/checkpoints/`",
    "ids 1000003 and 7600000", "episode i from seed 900,000 + i", "`--seed=100000`", "env.reset(seed=0)",
    "`f(model, z, seed=0)`", "the log: [section 5](../log/2026-12-22-probe-folds-act-32px.md)",
    "lerobot-eval's default start seed 1000", "a 64-d latent, dim 512, lr 2e-3, bf16, 16×16 frames",
    "decoded in one DataLoader worker per core", "machines with a GPU",
])
def test_the_rules_let_pass(text):
    assert not violations(text), violations(text)


# [text](target) and ![alt](target); a target may carry a title ("...") or be in <...>
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
DOCS = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", ROOT / "experiments" / "README.md",
        *sorted((ROOT / "docs").rglob("*.md"))]


CODE_BLOCK = re.compile(r"^(```|~~~).*?^\1", re.MULTILINE | re.DOTALL)


def anchors(page: Path) -> set[str]:
    """GitHub's heading anchors of a page: lower case, punctuation dropped, spaces to hyphens, -1, -2 ... on repeats."""
    found: set[str] = set()
    for heading in re.findall(r"^#+\s+(.*?)\s*$", CODE_BLOCK.sub("", page.read_text()), flags=re.MULTILINE):
        slug = re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")
        candidate, n = slug, 0
        while candidate in found:
            n += 1
            candidate = f"{slug}-{n}"
        found.add(candidate)
    return found


@pytest.mark.parametrize("page", DOCS, ids=[str(p.relative_to(ROOT)) for p in DOCS])
def test_relative_links_resolve(page):
    if not page.is_file():
        pytest.skip(f"{page.relative_to(ROOT)} does not exist")
    broken = []
    for target in LINK.findall(CODE_BLOCK.sub("", page.read_text())):
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # URL, mailto:
            continue
        path, _, anchor = target.partition("#")
        file = page.parent / path if path else page
        if not file.exists():
            broken.append(target)
        elif anchor and file.suffix == ".md" and anchor not in anchors(file):
            broken.append(f"{target} (no such heading)")
    assert not broken, f"{page.relative_to(ROOT)}: broken links: {broken}"
