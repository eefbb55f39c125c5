"""The README stays a front page, and every relative link in it and in docs/ leads to a file."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# [text](target) and ![alt](target); the target ends at whitespace or the closing parenthesis.
LINK = re.compile(r"!?\[[^\]]*\]\(\s*([^)\s]+)[^)]*\)")


def relative_links(markdown: str) -> list[str]:
    """Link targets of ``markdown`` that are paths (no URL scheme, not a bare #anchor), fragments cut."""
    no_code = re.sub(r"```.*?```", "", markdown, flags=re.S)
    targets = [m.group(1) for m in LINK.finditer(no_code)]
    return [t.split("#", 1)[0] for t in targets if not re.match(r"[a-z][a-z0-9+.-]*:", t) and not t.startswith("#")]


def test_link_finder_on_a_hand_written_page() -> None:
    page = "[a](docs/env.md) ![b](frame.png) [c](https://x.org/y) [d](#top) [e](SPEC.md#3-x)\n```\n[f](no.md)\n```"
    assert relative_links(page) == ["docs/env.md", "frame.png", "SPEC.md"]


def test_readme_front_page_stays_within_12000_characters() -> None:
    size = len((ROOT / "README.md").read_text(encoding="utf-8"))
    assert size <= 12_000, f"README.md has {size} characters (at most 12,000); move depth to docs/"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_points_to_an_existing_file(page: Path) -> None:
    links = relative_links(page.read_text(encoding="utf-8"))
    missing = [t for t in links if not (page.parent / t).exists()]
    assert not missing, f"{page.relative_to(ROOT)} links to missing files: {missing}"


def test_the_readme_links_every_docs_page() -> None:
    linked = {(ROOT / t).resolve() for t in relative_links((ROOT / "README.md").read_text(encoding="utf-8"))}
    unlinked = [p.name for p in PAGES[1:] if p.resolve() not in linked]
    assert not unlinked, f"docs pages the README does not link: {unlinked}"


def _board(headers: list[str], row: list[str]) -> str:
    """A LEADERBOARD.md in the leaderboard's layout: title, the ranked table, notes, per-scenario table, metrics."""
    return (
        "# Leaderboard: x\n\nGenerated.\n\n"
        f"| {' | '.join(headers)} |\n|{'---|' * len(headers)}\n| {' | '.join(row)} |\n\n"
        "Relative score: notes.\n\n## Mean return per scenario\n\n| entrant | s |\n|---|---|\n| `a` | -7 |\n\n"
        "Metrics (formulas in x):\n"
    )


def test_readme_tables_keep_the_chosen_columns_of_a_hand_written_leaderboard() -> None:

    from ubvms_bench.tools import update_readme as U

    headers = ["rank", "entrant", "return (↑)", "iae (m s, ↓)", "energy (N^2 s, ↓)", "relative score IQM [95% CI] (↑)"]
    board = _board(headers, ["1", "`a`", "-1 ± 0", "2 ± 0", "9 ± 1", "1.000 [1.000, 1.000]"])
    table = U.compact_table(board, ("rank", "entrant", "iae", "relative score IQM"))
    assert table.splitlines() == [
        "| rank | entrant | iae (m s, ↓) | relative score IQM [95% CI] (↑) |",
        "|---|---|---|---|",
        "| 1 | `a` | 2 ± 0 | 1.000 [1.000, 1.000] |",
    ]
    with pytest.raises(ValueError, match="has 2 of the columns"):
        U.compact_table(board, ("rank", "entrant", "rms_cross"))
    station = [*U.STATION_COLUMNS[:2], "energy", *U.STATION_COLUMNS[2:]]
    summary = U.leaderboard_summary(_board([f"{c} (u)" for c in station], [str(k) for k in range(len(station))]))
    assert "| 0 | 1 | 3 |" in summary and "| 2 |" not in summary  # the energy column is gone
    assert "Mean return per scenario\n" not in summary and "-7" not in summary
    assert "Relative score: notes." in summary and "Metrics (formulas" not in summary
