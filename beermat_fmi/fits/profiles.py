"""Profile-likelihood intervals of one parameter: where chi2, the others refitted, crosses a threshold."""

from __future__ import annotations

from typing import Callable


def interval(chi2_at: Callable, centre: float, first_step: float, lower: float, upper: float, threshold: float,
             start, steps: int = 10, bisections: int = 5) -> list:
    """[lo, hi] around the best value centre: chi2_at(v, start) -> (chi2 with the parameter held at v and the
    others refitted from start, their refitted values) rises above threshold outside. Each side steps out
    by first_step, doubling, up to steps times, then bisects the crossing bisections times; a side that
    reaches its bound (lower, upper) without crossing ends there, one that does not cross within the steps
    is None (open)."""
    ends = []
    for direction in (-1.0, 1.0):
        inside, from_, step, outside = centre, start, first_step, None
        limit = lower if direction < 0 else upper
        for _ in range(steps):
            if inside == limit:
                break
            v = min(max(centre + direction * step, lower), upper)
            c2, moved = chi2_at(v, from_)
            if c2 > threshold:
                outside = v
                break
            inside, from_, step = v, moved, 2 * step
        if outside is None:
            ends.append(float(inside) if inside == limit else None)
            continue
        for _ in range(bisections):
            mid = 0.5 * (inside + outside)
            c2, moved = chi2_at(mid, from_)
            if c2 > threshold:
                outside = mid
            else:
                inside, from_ = mid, moved
        ends.append(float(0.5 * (inside + outside)))
    return ends
