"""The matmul roofline both agent speed benchmarks divide by: plain `torch.mm` over the exact
GEMM shapes an agent's step runs, timed in the same process as the agent itself, so that the
achieved fraction does not depend on which CPU (or how loaded a VM) the run landed on."""

from __future__ import annotations

import time
from collections import Counter

import torch

Shape = tuple[int, int, int]  # (rows M, inner K, columns N) of one GEMM: (M×K) @ (K×N)


def flops(shapes: Counter[Shape]) -> float:
    """Multiply-adds of every GEMM in `shapes` (value = how many times the shape runs), ×2."""
    return float(sum(2 * m * k * n * count for (m, k, n), count in shapes.items()))


def gemm_seconds(
    shapes: Counter[Shape], dtype: torch.dtype = torch.float32, repeats: int = 3
) -> float:
    """Seconds for plain torch.mm over all of `shapes`, best of `repeats` after one warm-up.

    Backward GEMMs enter with their forward-sized shape (the same FLOPs; the transposed operand
    layout is not timed separately)."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    mats = [
        (torch.randn(m, k, dtype=dtype), torch.randn(k, n, dtype=dtype), count)
        for (m, k, n), count in shapes.items()
    ]
    outs = [torch.empty(x.shape[0], w.shape[1], dtype=dtype) for x, w, _ in mats]
    best = float("inf")
    for _ in range(repeats + 1):  # the first pass warms the allocator and oneDNN's kernels
        start = time.perf_counter()
        for (x, w, count), out in zip(mats, outs, strict=True):
            for _ in range(count):
                torch.mm(x, w, out=out)
        best = min(best, time.perf_counter() - start)
    return best
