"""The package's source reads in one width: no line over 120 characters (issue 24)."""

from pathlib import Path

MAX_LINE = 120
PACKAGE = Path(__file__).resolve().parents[1] / "bestview_drake"


def test_no_line_is_wider_than_120_characters():
    wide = [f"{path.relative_to(PACKAGE.parent)}:{number}: {len(line)} characters"
            for path in sorted(PACKAGE.rglob("*.py"))
            for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1)
            if len(line) > MAX_LINE]
    assert not wide, "\n".join(wide)
