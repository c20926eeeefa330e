"""
Benchmarks of ``make bench``: every module here with ``rows(quick) -> list[Row]`` is one.

Each row sets a measured figure beside a baseline measured in the same run, so the ratio
means something on a noisy machine; ``goal`` says what the project aims for.
"""
from __future__ import annotations

from typing import NamedTuple


class Row(NamedTuple):
    """One benchmark result."""

    name: str
    value: float
    unit: str
    baseline: float
    baseline_name: str
    goal: str
    met: bool
