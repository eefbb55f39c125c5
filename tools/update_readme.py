"""Fill the README's generated sections from the project's own outputs (never edited by hand).

python tools/update_readme.py [--results results] [--reproduction docs/reproduction] [--throughput docs/throughput.json]
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def replace_section(text: str, name: str, body: str) -> str:
    pattern = re.compile(rf"(<!-- BEGIN {name}[^>]*-->\n).*?(<!-- END {name} -->)", re.S)
    if not pattern.search(text):
        raise ValueError(f"README has no generated section {name!r}")
    return pattern.sub(lambda m: m.group(1) + body.rstrip() + "\n" + m.group(2), text)


def performance_md(path: Path) -> str:
    data = json.loads(path.read_text())
    if "markdown" in data:
        return data["markdown"]
    return "```json\n" + json.dumps(data, indent=1)[:4000] + "\n```"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--results", type=Path, default=ROOT / "results")
    p.add_argument("--reproduction", type=Path, default=ROOT / "docs" / "reproduction")
    p.add_argument("--throughput", type=Path, default=ROOT / "docs" / "throughput.json")
    args = p.parse_args()
    readme = ROOT / "README.md"
    text = readme.read_text()
    lb = args.results / "LEADERBOARD.md"
    if lb.exists():
        body = lb.read_text().split("\n", 1)[1]  # drop the H1 title
        text = replace_section(text, "leaderboard", body)
    claims = args.reproduction / "claims.md"
    if claims.exists():
        text = replace_section(text, "reproduction", claims.read_text())
    if args.throughput.exists():
        text = replace_section(text, "performance", performance_md(args.throughput))
    readme.write_text(text)
    print(f"updated {readme}")


if __name__ == "__main__":
    main()
