"""summary.csv: the cases of each combination of the non-seed factors, over their seeds, metric by metric.

One row per (combination, metric), in plan order: the non-seed factors' values, ``metric``,
``n`` (cases of the combination that gave the metric a value), ``mean``, ``sd`` and the 95 %
Student's t interval ``ci95_low``, ``ci95_high`` (cli.studies.stats; empty with n = 1).
Only cases that finished cleanly count (exit code 0, no error); a metric is summarised when
every value it has is a number.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from cli.studies.metrics import failed
from cli.studies.stats import t_interval

SEED = "seed"
COLUMNS = ("metric", "n", "mean", "sd", "ci95_low", "ci95_high")
DIGITS = 6


def _number(value: object) -> float | None:
    """The cell as a number; None when empty; ValueError when it is text."""
    if value is None or value == "":
        return None
    if isinstance(value, bool):
        raise ValueError(value)
    return float(value)  # type: ignore[arg-type]


def _numeric(rows: Sequence[Mapping[str, Any]], metric: str) -> bool:
    """Whether every value of `metric` is a number (not a safety value written as text)."""
    try:
        for row in rows:
            _number(row.get(metric))
    except (TypeError, ValueError):
        return False
    return True


def _rounded(value: float | None) -> float | None:
    return None if value is None else round(value, DIGITS)


def summary_columns(factors: Sequence[str]) -> list[str]:
    return [*(f for f in factors if f != SEED), *COLUMNS]


def summarise(rows: Sequence[Mapping[str, Any]], factors: Sequence[str], metrics: Sequence[str]) -> list[dict[str, Any]]:
    """The summary rows of results rows (computed or read back from results.csv), in the rows' order."""
    grouping = [f for f in factors if f != SEED]
    groups: dict[tuple[str, ...], list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(tuple(str(row.get(f, "")) for f in grouping), []).append(row)
    numeric = [m for m in metrics if _numeric([row for row in rows if not failed(row)], m)]
    out = []
    for members in groups.values():
        good = [row for row in members if not failed(row)]
        for metric in numeric:
            sample = [v for row in good if (v := _number(row.get(metric))) is not None]
            estimate = t_interval(sample)
            out.append({**{f: members[0].get(f) for f in grouping}, "metric": metric, "n": estimate.n,
                        "mean": _rounded(estimate.mean), "sd": _rounded(estimate.sd),
                        "ci95_low": _rounded(estimate.low), "ci95_high": _rounded(estimate.high)})
    return out
