"""docs/model.md is the model's account: every reference to it names a section that exists, none to SPEC."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "docs" / "model.md"
SOURCES = [*ROOT.glob("src/hexapod/**/*.py"), *ROOT.glob("tests/*.py"), *ROOT.glob("benchmarks/*.py"),
           *ROOT.glob("docs/*.md"), ROOT / "README.md", ROOT / "config" / "robot.toml"]
QUOTED = re.compile(r'docs/model\.md[,;]? ("[^"]+"(?:(?:,| and| to|;)? "[^"]+")*)')
ANCHOR = re.compile(r"docs/model\.md#([a-z0-9-]+)")


def headings() -> set[str]:
    return {line[3:].strip() for line in MODEL.read_text(encoding="utf-8").splitlines() if line.startswith("## ")}


def anchor(heading: str) -> str:
    return re.sub(r"[^a-z0-9 -]", "", heading.lower()).replace(" ", "-")


def test_every_reference_names_a_section():
    known = headings()
    anchors = {anchor(h) for h in known}
    seen = 0
    for path in SOURCES:
        text = path.read_text(encoding="utf-8")
        for match in QUOTED.finditer(text):
            for name in re.findall(r'"([^"]+)"', match.group(1)):
                seen += 1
                assert name in known, f"{path.relative_to(ROOT)}: docs/model.md has no section {name!r}"
        for match in ANCHOR.finditer(text):
            seen += 1
            assert match.group(1) in anchors, f"{path.relative_to(ROOT)}: docs/model.md has no #{match.group(1)}"
    assert seen >= 20  # the code really points there


def test_nothing_points_to_spec():
    offenders = [f"{path.relative_to(ROOT)}:{n}" for path in SOURCES if path != Path(__file__).resolve()
                 for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1)
                 if re.search(r"SPEC ?(§|\(\d)", line)]
    assert offenders == []
