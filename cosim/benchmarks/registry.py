"""Registry of benchmarks: name, unit, samples, and an optional side-by-side baseline."""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from cosim.plugins import import_modules

_BENCHES: dict[str, "Benchmark"] = {}


@dataclass(frozen=True)
class Benchmark:
    name: str
    unit: str
    func: Callable[[], "Samples"]
    doc: str = ""


@dataclass
class Samples:
    """Measured repeats of one benchmark, with an optional baseline measured in the same run."""

    values: Sequence[float]
    baseline: str | None = None
    baseline_values: Sequence[float] | None = None


@dataclass
class BenchResult:
    name: str
    unit: str
    median: float
    p99: float
    repeats: int
    baseline: str | None
    baseline_median: float | None
    ratio: float | None
    error: str | None = None
    baseline_p99: float | None = None

    def as_json(self) -> dict:
        out = {k: getattr(self, k) for k in
               ("name", "unit", "median", "p99", "repeats", "baseline", "baseline_median", "baseline_p99",
                "ratio")}
        if self.error:
            out["error"] = self.error
        return out


def benchmark(name: str, unit: str):
    """Decorator registering ``func`` (returning :class:`Samples`) as the benchmark ``name``."""

    def register(func):
        if name in _BENCHES:
            raise ValueError(f"benchmark {name!r} is registered twice")
        _BENCHES[name] = Benchmark(name, unit, func, (func.__doc__ or "").strip())
        return func

    return register


def time_call(fn: Callable[[], object], repeats: int, inner: int = 1, scale: float = 1e6) -> list[float]:
    """Time ``fn`` ``repeats`` times, each sample the mean of ``inner`` calls, in seconds * ``scale``."""
    fn()  # warm-up
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        out.append((time.perf_counter() - t0) / inner * scale)
    return out


def _load_bench_modules() -> None:
    import_modules(__package__, "_bench")


def all_benchmarks() -> list[Benchmark]:
    _load_bench_modules()
    return [_BENCHES[k] for k in sorted(_BENCHES)]


def _summarise(b: Benchmark, s: Samples) -> BenchResult:
    v = np.asarray(s.values, dtype=float)
    med, p99 = float(np.median(v)), float(np.percentile(v, 99))
    base_med = base_p99 = ratio = None
    if s.baseline_values is not None and len(s.baseline_values):
        bv = np.asarray(s.baseline_values, dtype=float)
        base_med, base_p99 = float(np.median(bv)), float(np.percentile(bv, 99))
        ratio = med / base_med if base_med > 0 else None
    return BenchResult(b.name, b.unit, med, p99, int(v.size), s.baseline, base_med, ratio, baseline_p99=base_p99)


def run_benchmarks(pattern: str | None = None) -> list[BenchResult]:
    """Run every benchmark whose name contains ``pattern``; BLAS threads are pinned to one."""
    os.environ["OMP_NUM_THREADS"] = "1"
    results = []
    for b in all_benchmarks():
        if pattern is not None and pattern not in b.name:
            continue
        try:
            results.append(_summarise(b, b.func()))
        except Exception as exc:  # a broken benchmark is reported, the others still run
            results.append(BenchResult(b.name, b.unit, float("nan"), float("nan"), 0, None, None, None,
                                       f"{type(exc).__name__}: {exc}"))
    return results
