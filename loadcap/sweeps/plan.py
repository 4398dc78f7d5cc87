"""Which point warm-starts which: anchors solved cold, chains of neighbours from them.

Warm starts and parallelism pull in opposite directions: a chain in which every point
starts from its neighbour's solution is sequential, while points solved cold are
independent.  loadcap takes the middle road, and makes it depend on the points only (never
on the number of workers), so that a sweep gives the same table serially, on a process pool
or on a Dask cluster:

* The points lie on a grid (one axis per swept parameter, in the order of the values).
  Along each *chained* axis every ``anchor_every``-th index is an anchor index, the first
  one ``anchor_every // 2`` from the start, so that no point is more than
  ``anchor_every // 2`` steps from an anchor index.
* A point whose indices are all anchor indices is an *anchor*: it starts from the quintic
  (cold).  Every other point starts from the solution of its neighbour one step toward the
  nearest anchor index, along the first axis on which it is not at an anchor index.

* An *upward* axis (the durations of a payload-duration curve) chains one way only: anchors
  at ``0, every, 2 every, ...`` and each other point starts from the point just below it.
  A shorter motion's solution stretched to a longer time stays feasible (slower means lower
  inertial torques and speeds), while a longer one squeezed into less time usually needs a
  restoration phase first (on the seed task's 17-point curve, 0.4-2 s at 40 nodes, upward
  chains took 1373 LPs, both-way chains 2165, cold starts 1868; ``benchmarks/sweep.py``
  measures upward chains against cold starts).  The problem has local optima, and a chain
  follows the branch its anchor found: the seed curve jumps where an anchor lands on a
  better branch than the chain below it (``benchmarks/results/sweep.md``).

So the points form trees rooted at the anchors.  The anchors run in parallel first; as a
point finishes, its children are submitted, so the work fans out along chains of at most
``anchor_every // 2`` steps per axis.  Axes that are not chained (the axes of a centre-of-mass
chart: different directions are not neighbours) treat every index as an anchor index.

``anchor_every = 1`` makes every point an anchor (all cold, as parallel as it gets); a
value at least twice the number of points gives one anchor in the middle and two chains.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from ..errors import InputError


@dataclass(frozen=True)
class Axis:
    """One axis of the grid of points.

    Attributes
    ----------
    size : int
    chained : bool
        Whether neighbours along it warm-start each other.
    upward : bool
        Chains run toward higher indices only (anchors at ``0, every, 2 every, ...``, parent
        ``i - 1``), instead of both ways from anchors in the middle of their stretch.
    """

    size: int
    chained: bool = True
    upward: bool = False


@dataclass
class Point:
    """One point of a sweep.

    Attributes
    ----------
    index : int
        Position in the sweep (the ``point`` column).
    grid : tuple of int
        Indices along the axes of the sweep's grid.
    values : dict
        Column -> value: the parameters and the info columns of the row.
    change : dict
        What differs from the base task: ``{"duration": s}``, ``{"com_offset": [3]}`` or
        ``{"goal": [n]}`` (plain numbers, shipped to the workers).
    preset : (status, message) or None
        A point that is not solved (e.g. ``("unreachable", ...)``): its row is final.
    """

    index: int
    grid: tuple[int, ...]
    values: dict
    change: dict = field(default_factory=dict)
    preset: tuple[str, str] | None = None


def default_anchor_every(axes: Sequence[Axis]) -> int:
    """8 along one chained axis, 4 on a 2-D grid, 2 beyond (anchors stay ~1/8 or 1/16)."""
    chained = sum(1 for a in axes if a.chained and a.size > 1)
    return {0: 1, 1: 8, 2: 4}.get(chained, 2)


def anchor_indices(size: int, every: int) -> list[int]:
    """Anchor indices along an axis of ``size`` points (see the module docstring)."""
    if size <= 0:
        return []
    anchors = list(range(every // 2, size, every))
    return anchors or [(size - 1) // 2]


def plan_parents(
    points: Sequence[Point], axes: Sequence[Axis], anchor_every: int | None = None
) -> dict[int, int | None]:
    """Point index -> index of the point whose solution warm-starts it (None: cold)."""
    every = default_anchor_every(axes) if anchor_every is None else anchor_every
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise InputError(f"anchor_every must be a positive integer, got {anchor_every!r}")
    nearest: list[dict[int, int] | None] = []
    for axis in axes:
        if not axis.chained:
            nearest.append(None)
            continue
        if axis.upward:
            nearest.append({i: i - i % every for i in range(axis.size)})
            continue
        anchors = anchor_indices(axis.size, every)
        # ties go to the lower anchor, so that the plan is one function of the grid
        nearest.append(
            {i: min(anchors, key=lambda a, i=i: (abs(a - i), a)) for i in range(axis.size)}
        )
    where = {p.grid: p.index for p in points}
    parents: dict[int, int | None] = {}
    for p in points:
        parent = None
        for a, near in enumerate(nearest):
            if near is None:
                continue
            i = p.grid[a]
            target = near[i]
            if target == i:
                continue
            step = 1 if target > i else -1
            grid = (*p.grid[:a], i + step, *p.grid[a + 1 :])
            parent = where.get(grid)
            break
        parents[p.index] = parent
    return parents


def children_of(parents: dict[int, int | None]) -> dict[int, list[int]]:
    children: dict[int, list[int]] = {i: [] for i in parents}
    for child, parent in parents.items():
        if parent is not None:
            children[parent].append(child)
    return children
