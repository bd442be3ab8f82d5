"""Percentile summaries of measured values (latencies, per-caption times) for the benchmarks' JSON and tables."""

from collections.abc import Sequence

import numpy as np


def percentiles(values: Sequence[float], digits: int | None = None) -> dict[str, float | int | None]:
    """``{"p50", "p95", "max", "n"}`` of `values` (linear interpolation, as numpy.percentile); ``None`` for each
    figure of an empty list, so the JSON says "not measured" rather than NaN. `digits` rounds the figures."""
    if not values:
        return {"p50": None, "p95": None, "max": None, "n": 0}
    arr = np.asarray(values, dtype=np.float64)
    figures = (float(np.percentile(arr, 50)), float(np.percentile(arr, 95)), float(arr.max()))
    if digits is not None:
        figures = tuple(round(f, digits) for f in figures)  # type: ignore[assignment]
    return {"p50": figures[0], "p95": figures[1], "max": figures[2], "n": len(values)}


def fmt(value: float | int | None, spec: str = ".1f") -> str:
    """`value` formatted with `spec`, or "-" for a figure that was not measured."""
    return "-" if value is None else format(value, spec)
