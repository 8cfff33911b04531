"""The scale γ ∈ [0, 1] of a request whose predicted cost the tank must be able to pay."""

from __future__ import annotations

import numpy as np

from mapping.jit import njit


@njit(cache=True)
def _cost(gamma: float, a: np.ndarray, b: np.ndarray, c0: np.ndarray) -> float:
    """Σ max(0, c0 + γ a + γ² b)."""
    total = 0.0
    for i in range(a.shape[0]):
        c = c0[i] + gamma * (a[i] + gamma * b[i])
        if c > 0.0:
            total += c
    return total


@njit(cache=True)
def scale_for(a: np.ndarray, b: np.ndarray, c0: np.ndarray, budget_j: float) -> float:
    """Largest γ ∈ [0, 1] with Σ_i max(0, c0_i + γ a_i + γ² b_i) <= budget (b_i >= 0), by
    bisection to the last bit (compiled: 52 steps on a few terms cost well under a µs)."""
    budget = max(0.0, budget_j)
    if _cost(1.0, a, b, c0) <= budget:
        return 1.0
    if _cost(0.0, a, b, c0) > budget:
        return 0.0
    lo, hi = 0.0, 1.0  # affordable(lo), not affordable(hi)
    for _ in range(52):
        mid = 0.5 * (lo + hi)
        if _cost(mid, a, b, c0) <= budget:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True)
def scale_for_one(a: float, b: float, budget_j: float) -> float:
    """scale_for with a single term and c0 = 0: largest γ ∈ [0, 1] with γ a + γ² b <= budget."""
    return scale_for(np.array([a]), np.array([b]), np.zeros(1), budget_j)


def affordable_scale(a: np.ndarray | list[float] | float, b: np.ndarray | list[float] | float,
                     budget_j: float, c0: np.ndarray | list[float] | float = 0.0) -> float:
    """Largest γ ∈ [0, 1] with Σ_i max(0, c0_i + γ a_i + γ² b_i) <= budget (b_i >= 0).

    One term per port (a fingertip, or the whole joint reference): a port's credit is not
    counted against another port's cost, so the plan holds even when a device scales or drops
    one finger's force on its own (ramp, trip). Each term is convex in γ, so the affordable
    set is an interval [0, γ*] and bisection on "affordable" converges to γ* (a root finder
    could stop at the left end of a flat zero stretch, e.g. a < 0 with budget 0). The cost
    of a held force is linear plus its self-acceleration term, that of a spring reference
    step quadratic (ports.reference_work). Returns 0 when even γ = 0 is not affordable.
    """
    a_ = np.array(a, dtype=np.float64).ravel()
    b_ = np.array(b, dtype=np.float64).ravel()
    c0_ = np.broadcast_to(np.array(c0, dtype=np.float64).ravel(), a_.shape).copy()
    if b_.shape != a_.shape:
        raise ValueError(f"linear costs {a_} and quadratic costs {b_} differ in length")
    if np.any(b_ < 0.0):
        raise ValueError(f"quadratic costs {b_.tolist()} must be non-negative")
    return scale_for(a_, b_, c0_, float(budget_j))
