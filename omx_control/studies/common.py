"""What every study shares: a result with named checks, a text table, and where its files go."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Check:
    """One pass/fail criterion of a study: `measured` against `limit` with a human-readable statement."""

    name: str
    measured: float
    limit: float
    passed: bool
    unit: str = ""

    def line(self) -> str:
        verdict = "PASS" if self.passed else "FAIL"
        return f"  [{verdict}] {self.name}: {self.measured:.3g} {self.unit} (limit {self.limit:.3g} {self.unit})"


@dataclass
class StudyResult:
    """Printed table, the checks, and the files written (plots, data)."""

    title: str
    table: str
    checks: list[Check] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def report(self) -> str:
        lines = [self.title, "", self.table, "", "checks:"] + [c.line() for c in self.checks]
        if self.files:
            lines += ["", "files:"] + [f"  {p}" for p in self.files]
        return "\n".join(lines)


def format_table(header: list[str], rows: list[list], widths: list[int] | None = None) -> str:
    """A plain fixed-width table (strings as given, floats with 4 significant digits)."""
    cells = [[c if isinstance(c, str) else f"{c:.4g}" for c in row] for row in rows]
    widths = widths or [max(len(h), *(len(r[i]) for r in cells)) for i, h in enumerate(header)]
    fmt = "  ".join(f"{{:>{w}}}" for w in widths)
    return "\n".join([fmt.format(*header), fmt.format(*["-" * w for w in widths])] + [fmt.format(*r) for r in cells])


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only: studies run headless, in CI too)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt
