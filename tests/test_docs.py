"""The repository carries its own documentation: every "spec X.Y" the code and docs cite is a section of
docs/spec.md, no tracked file points outside the repository, and the README stays a short reference."""

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CITATION = re.compile(r"\bspec (\d+(?:\.\d+)?[a-z]?)\b")
OUTSIDE = re.compile(r"\.\./shared|(?<![\w.])/(?:work|home|root|farm|Users)/")
"""A path a user who clones the repository does not have: the build machine's shared folder or its home."""


def tracked(*patterns: str) -> list[Path]:
    names = subprocess.run(["git", "ls-files", *patterns], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    return [ROOT / name for name in names if (ROOT / name).is_file()]


def spec_sections() -> set[str]:
    headings = re.findall(r"^#{2,3} (\d+(?:\.\d+)?[a-z]?)\.? ", (ROOT / "docs" / "spec.md").read_text(), re.M)
    return set(headings)


def test_the_spec_numbers_its_sections():
    assert {"1", "1.1", "1.6", "1.7a", "1.7b", "1.8", "2", "3", "4.0", "4.4", "5", "6"} <= spec_sections()


def test_every_spec_citation_is_a_section_of_docs_spec():
    sections, missing = spec_sections(), []
    for path in tracked("*.py", "*.md"):
        for number, line in ((m.group(1), n) for n, text in enumerate(path.read_text().splitlines(), 1)
                             for m in CITATION.finditer(text)):
            if number not in sections:
                missing.append(f"{path.relative_to(ROOT)}:{line}: spec {number}")
    assert not missing, "citations of sections docs/spec.md does not have:\n" + "\n".join(missing)
    old_name = re.compile("SPEC" + r" \d|SPEC\.md")  # the requirements this page replaced, not in the repository
    assert not [p for p in tracked("*.py", "*.md") if old_name.search(p.read_text())], "the spec is docs/spec.md"


def test_no_tracked_file_points_outside_the_repository():
    found = []
    for path in tracked():
        try:
            text = path.read_text()
        except UnicodeDecodeError:  # a figure or a checkpoint
            continue
        found += [f"{path.relative_to(ROOT)}:{n}: {line.strip()[:100]}" for n, line in enumerate(text.splitlines(), 1)
                  if OUTSIDE.search(line)]
    assert not found, "paths outside the repository:\n" + "\n".join(found)


def test_the_readme_is_a_reference_that_starts_with_the_two_commands():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 320
    first_block = text.split("```")[1]
    assert "make demo" in first_block and "make test" in first_block
    for page in ("docs/spec.md", "docs/findings.md", "docs/rules.md", "LEADERBOARD.md"):
        assert page in text and (ROOT / page).exists(), page
    assert not re.search(r"\b20\d\d-\d\d-\d\d\b", text), "no dated remarks in the README"


def test_docs_hold_no_patch_or_scratch_file():
    kept = {".md", ".py", ".csv", ".png"}
    assert not [p for p in tracked("docs") if p.suffix not in kept], "docs/ holds pages, scripts and their data only"
