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
from dataclasses import dataclass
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


@dataclass
class HandlerCounts:
    """One handler's fuzzing counts: cases ``tried``, of them generated ``valid``; valid cases the handler
    ``accepted``, invalid ones it ``refused`` with the expected error; ``handled``: cases whose checks all passed."""

    tried: int = 0
    valid: int = 0
    accepted: int = 0
    refused: int = 0
    handled: int = 0

    @property
    def invalid(self) -> int:
        return self.tried - self.valid


class CaseTally:
    """Fuzzing counts per handler, for cases generated valid or invalid on purpose.

    ``run`` counts one case and calls the handler: a valid case must be accepted (its value is returned
    for the caller's checks, after which the caller calls ``handled``), an invalid one must be refused
    with the expected error type and a message (counted handled at once; the error is returned).
    ``check`` fails unless every case tried was handled, every valid one accepted, every invalid one
    refused, and each kind was generated at least a given number of times: a handler that refused
    everything, accepted everything or was never reached fails it.
    """

    def __init__(self, refusal: str) -> None:
        self.refusal = refusal
        self.counts: dict[str, HandlerCounts] = {}

    def reset(self, name: str) -> None:
        self.counts[name] = HandlerCounts()

    def run(self, name: str, valid: bool, call: Callable[[], Any], refusal: type[Exception]) -> Any:
        """``call()`` for a valid case; for an invalid one the ``refusal`` it raised.

        AssertionError if a valid case is refused with ``refusal``, an invalid one is accepted, or the
        refusal has no message; any other exception propagates.
        """
        counts = self.counts.setdefault(name, HandlerCounts())
        counts.tried += 1
        counts.valid += int(valid)
        try:
            result = call()
        except refusal as exc:
            if valid:
                raise AssertionError(f"{name}: a valid case was refused: {type(exc).__name__}: {exc}") from exc
            if not str(exc):
                raise AssertionError(f"{name}: {type(exc).__name__} without a message") from exc
            counts.refused += 1
            counts.handled += 1
            return exc
        if not valid:
            raise AssertionError(f"{name}: an invalid case was accepted (expected {refusal.__name__}): "
                                 f"{result!r:.300}")
        counts.accepted += 1
        return result

    def handled(self, name: str) -> None:
        """The caller's checks of an accepted value passed."""
        self.counts[name].handled += 1

    def check(self, name: str, min_valid: int, min_invalid: int) -> HandlerCounts:
        """``name``'s counts; AssertionError unless they add up and each kind was generated often enough."""
        c = self.counts.get(name, HandlerCounts())
        problems = []
        if c.handled != c.tried:
            problems.append(f"{c.tried - c.handled} of {c.tried} cases not handled")
        if c.accepted != c.valid:
            problems.append(f"{c.accepted} of {c.valid} valid cases accepted")
        if c.refused != c.invalid:
            problems.append(f"{c.refused} of {c.invalid} invalid cases refused")
        if c.valid < min_valid:
            problems.append(f"{c.valid} valid cases generated, fewer than {min_valid}")
        if c.invalid < min_invalid:
            problems.append(f"{c.invalid} invalid cases generated, fewer than {min_invalid}")
        assert not problems, f"{name}: {'; '.join(problems)} ({c})"
        return c

    def report(self) -> None:
        """One reliability row per handler."""
        for name, c in self.counts.items():
            record_row(f"fuzz: {name}", c.tried, c.handled,
                       note=f"{c.valid} valid: {c.accepted} accepted; {c.invalid} invalid: {c.refused} refused "
                            f"({self.refusal})")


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
