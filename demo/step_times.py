#!/usr/bin/env python3
"""Where `make demo`'s minutes went: the steps demo/timed.sh recorded, longest first.

Usage: python demo/step_times.py demo-out/step-times.tsv [--top 15]
Prints the wall time of the whole run, the time per subcommand and per dataset folder,
and the longest single steps.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("times", type=Path)
    parser.add_argument("--top", type=int, default=15)
    args = parser.parse_args()
    steps = []
    for line in args.times.read_text().splitlines():
        start, end, command = line.split("\t", 2)
        steps.append((float(end) - float(start), float(start), float(end), command))
    if not steps:
        print(f"{args.times}: no steps recorded", file=sys.stderr)
        return 1
    wall = max(s[2] for s in steps) - min(s[1] for s in steps)
    total = sum(s[0] for s in steps)
    print(f"\n== where the demo's time went: {len(steps)} terrainctl steps, {total:.0f} s of "
          f"{wall:.0f} s wall ({wall - total:.0f} s outside terrainctl)")  # fmt: skip
    by_command: dict[str, float] = defaultdict(float)
    by_world: dict[str, float] = defaultdict(float)
    for secs, _, _, command in steps:
        words = command.split()
        by_command[words[0] if words else "?"] += secs
        folder = next((w for w in words[1:] if "/" in w and not w.startswith("-")), "")
        parts = Path(folder).parts
        by_world[parts[1] if len(parts) > 1 and parts[0] == "demo-out" else folder or "-"] += secs
    for title, table in (("per subcommand", by_command), ("per world", by_world)):
        ranked = sorted(table.items(), key=lambda kv: -kv[1])
        print(f"  {title}: " + ", ".join(f"{k} {v:.0f} s" for k, v in ranked))
    print(f"  longest {min(args.top, len(steps))} steps:")
    for secs, _, _, command in sorted(steps, reverse=True)[: args.top]:
        print(f"    {secs:7.1f} s  {command[:110]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
