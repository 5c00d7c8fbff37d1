"""The reliability table of ``make reliability``: one row per fault or input class.

Reliability tests call :func:`record_row`; rows go to the JSON-lines file named by the
environment variable ``LDOG_RELIABILITY_LOG`` (nothing is written when it is unset, so a
plain ``make test`` leaves no files). ``python -m ldog_tools.faults.fault_report FILE`` prints the
table, summing rows of the same class: cases tried, cases handled, messages lost.
"""

from __future__ import annotations

import json
import os
import sys
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

ENV_VAR = "LDOG_RELIABILITY_LOG"
COLUMNS = ("fault / input class", "cases tried", "handled", "lost messages", "notes")


def record_row(fault: str, tried: int, handled: int, lost: int = 0, note: str = "") -> None:
    """Append one result to the reliability log, if one is configured."""
    path = os.environ.get(ENV_VAR)
    if not path:
        return
    row = {"fault": fault, "tried": int(tried), "handled": int(handled), "lost": int(lost), "note": note}
    with open(path, "a") as f:
        f.write(json.dumps(row) + "\n")


class CaseTally:
    """Fuzzing counts per handler: tried, handled (no crash), refused with a project error."""

    def __init__(self, refusal: str) -> None:
        self.refusal = refusal
        self.counts: dict[str, list[int]] = {}

    def tried(self, name: str) -> None:
        self.counts.setdefault(name, [0, 0, 0])[0] += 1

    def handled(self, name: str, refused: bool) -> None:
        self.counts[name][1] += 1
        self.counts[name][2] += int(refused)

    def attempt(self, name: str, call: Callable[[], Any], refusal: type[Exception]) -> tuple[bool, Any]:
        """``(False, call())``, or ``(True, None)`` once a ``refusal`` with a message is counted as handled."""
        try:
            return False, call()
        except refusal as exc:
            if not str(exc):
                raise AssertionError(f"{name}: {type(exc).__name__} without a message") from exc
            self.handled(name, True)
            return True, None

    def report(self) -> None:
        """One reliability row per handler."""
        for name, (tried, ok, refused) in self.counts.items():
            record_row(f"fuzz: {name}", tried, ok, note=f"{refused} refused ({self.refusal}), {ok - refused} accepted")


def table(rows: list[dict]) -> str:
    """A Markdown table of ``rows`` summed by fault class (in first-seen order)."""
    merged: dict[str, dict] = defaultdict(lambda: {"tried": 0, "handled": 0, "lost": 0, "notes": []})
    for row in rows:
        m = merged[row["fault"]]
        m["tried"] += row["tried"]
        m["handled"] += row["handled"]
        m["lost"] += row["lost"]
        if row.get("note"):
            m["notes"].append(row["note"])
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for fault, m in merged.items():
        lines.append(f"| {fault} | {m['tried']} | {m['handled']} | {m['lost']} | {'; '.join(m['notes'])} |")
    total_tried = sum(m["tried"] for m in merged.values())
    total_handled = sum(m["handled"] for m in merged.values())
    lines.append(f"| **total** | {total_tried} | {total_handled} | {sum(m['lost'] for m in merged.values())} | |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m ldog_tools.faults.fault_report RELIABILITY_LOG.jsonl", file=sys.stderr)
        return 2
    path = Path(argv[0])
    if not path.is_file():
        print(f"fault_report: error: {path} does not exist (did the reliability tests run?)", file=sys.stderr)
        return 1
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    print(table(rows))
    gaps = sorted({r["fault"] for r in rows if r["handled"] < r["tried"]})
    if gaps:
        print(f"\n{len(gaps)} class(es) with unhandled cases: {', '.join(gaps)}")
    return 0  # pass/fail is pytest's; this only reports


if __name__ == "__main__":
    sys.exit(main())
