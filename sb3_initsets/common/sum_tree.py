"""Array-backed sum tree (with a companion min tree) for proportional prioritized replay.

Classes:
    SumTree: leaf priorities in a ``branching``-ary tree stored level by level; batch updates
        and batch prefix-sum search are vectorised over the batch with NumPy, and the only
        Python loop is over tree levels (5 levels for 3e5 leaves with the default branching 16).

Reference: Schaul et al., "Prioritized Experience Replay", ICLR 2016, Sec. 3.3 and Appendix B.2.1
(proportional variant, sum-tree, stratified sampling). A wide tree does the same work as the
binary one in the paper with about four times fewer levels, and on small batches NumPy's cost is
per call, not per element.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SumTree"]


class SumTree:
    """Sum tree over ``capacity`` non-negative leaf values, plus a min tree over the same leaves.

    Level ``l`` (``0`` = root, ``depth`` = leaves) is a flat array of ``branching ** l`` nodes;
    the children of node ``i`` at level ``l`` are nodes ``i * branching ... i * branching +
    branching - 1`` at level ``l + 1``, i.e. row ``i`` of that level reshaped to
    ``(-1, branching)``. Parents are recomputed from their children on every update (no running
    deltas), so sums never drift. Unused leaves hold 0 in the sum tree and ``inf`` in the min
    tree: they are never sampled and never the minimum.

    :param capacity: number of leaves (transitions) the tree can index.
    :param branching: children per node (>= 2).
    :raises ValueError: if ``capacity`` is not a positive integer or ``branching < 2``.

    Examples:
        >>> import numpy as np
        >>> tree = SumTree(4)
        >>> tree.update(np.array([0, 1, 2, 3]), np.array([1.0, 0.0, 3.0, 0.0]))
        >>> tree.total, tree.min
        (4.0, 0.0)
        >>> tree.find_prefix_sum(np.array([0.5, 1.0, 3.9])).tolist()
        [0, 2, 2]
    """

    def __init__(self, capacity: int, branching: int = 16) -> None:
        if (
            not isinstance(capacity, (int, np.integer))
            or isinstance(capacity, bool)
            or capacity < 1
        ):
            raise ValueError(f"SumTree capacity must be a positive integer, got {capacity!r}")
        if (
            not isinstance(branching, (int, np.integer))
            or isinstance(branching, bool)
            or branching < 2
        ):
            raise ValueError(f"SumTree branching must be an integer >= 2, got {branching!r}")
        self.capacity = int(capacity)
        self.branching = int(branching)
        depth = 0
        while self.branching**depth < self.capacity:
            depth += 1
        self.depth = depth
        self._sums = [
            np.zeros(self.branching**level, dtype=np.float64) for level in range(depth + 1)
        ]
        self._mins = [
            np.full(self.branching**level, np.inf, dtype=np.float64) for level in range(depth + 1)
        ]
        # children of every node of level l, as rows: views of level l + 1
        self._sum_rows = [level.reshape(-1, self.branching) for level in self._sums[1:]]
        self._min_rows = [level.reshape(-1, self.branching) for level in self._mins[1:]]

    @property
    def total(self) -> float:
        """Sum of all leaf values."""
        return float(self._sums[0][0])

    @property
    def min(self) -> float:
        """Smallest value among leaves that were ever set (``inf`` if none)."""
        return float(self._mins[0][0])

    def __len__(self) -> int:
        return self.capacity

    def __getitem__(self, indices: np.ndarray | int) -> np.ndarray:
        """Leaf values at ``indices``."""
        return self._sums[self.depth][indices]

    def clear(self) -> None:
        """Set every leaf back to empty (0 in the sum tree, ``inf`` in the min tree)."""
        for level in self._sums:
            level.fill(0.0)
        for level in self._mins:
            level.fill(np.inf)

    def update(self, indices: np.ndarray, values: np.ndarray | float) -> None:
        """Set leaf ``indices[k]`` to ``values[k]`` and refresh every ancestor.

        Ancestors are recomputed from their children, so repeated indices in one call are safe
        (the last value written to a leaf wins; a parent listed twice gets the same value twice).

        :param indices: leaf indices in ``[0, capacity)``, shape ``(k,)``.
        :param values: non-negative finite values, shape ``(k,)`` or a scalar.
        :raises ValueError: on an index out of range or a negative / non-finite value.
        """
        if np.ndim(indices) == 0 or len(indices) == 1:
            # Scalar fast path (one env adding one transition per step)
            index = int(np.reshape(indices, -1)[0])
            value = float(np.reshape(values, -1)[0])
            if not 0 <= index < self.capacity:
                raise ValueError(f"SumTree index must be in [0, {self.capacity}), got {index}")
            if not 0.0 <= value < np.inf:
                raise ValueError(f"SumTree values must be finite and >= 0, got {value}")
            self._sums[self.depth][index] = value
            self._mins[self.depth][index] = value
            for level in range(self.depth - 1, -1, -1):
                index //= self.branching
                self._sums[level][index] = self._sum_rows[level][index].sum()
                self._mins[level][index] = self._min_rows[level][index].min()
            return

        indices = np.asarray(indices, dtype=np.int64).reshape(-1)
        values = np.asarray(values, dtype=np.float64)
        if indices.size == 0:
            return
        if indices.min() < 0 or indices.max() >= self.capacity:
            bad = indices[(indices < 0) | (indices >= self.capacity)][0]
            raise ValueError(f"SumTree index must be in [0, {self.capacity}), got {int(bad)}")
        # min >= 0 and max < inf: both fail on a NaN, so this is "finite and >= 0"
        if not (values.min() >= 0.0 and values.max() < np.inf):
            flat_values = np.broadcast_to(values, indices.shape)
            bad = flat_values[~np.isfinite(flat_values) | (flat_values < 0)][0]
            raise ValueError(f"SumTree values must be finite and >= 0, got {float(bad)}")
        self._sums[self.depth][indices] = values
        self._mins[self.depth][indices] = values
        branching, add, minimum = self.branching, np.add.reduce, np.minimum.reduce
        for level in range(self.depth - 1, 0, -1):
            indices = indices // branching
            self._sums[level][indices] = add(self._sum_rows[level].take(indices, axis=0), axis=1)
            self._mins[level][indices] = minimum(
                self._min_rows[level].take(indices, axis=0), axis=1
            )
        if self.depth > 0:  # the root: its one row of children, reduced the same way
            self._sums[0][0] = add(self._sums[1])
            self._mins[0][0] = minimum(self._mins[1])

    def find_prefix_sum(self, values: np.ndarray) -> np.ndarray:
        """For each ``u`` in ``values``, the leaf ``j`` with ``cumsum[j-1] <= u < cumsum[j]``.

        Every returned leaf has a strictly positive value: zero-valued leaves are skipped, and a
        target at or past ``total`` (rounding) maps to the last leaf with a positive value.

        :param values: prefix sums in ``[0, total)``, shape ``(k,)``.
        :return: leaf indices, shape ``(k,)``, dtype int64.
        :raises ValueError: if the tree is empty (``total == 0``).
        """
        if not self._sums[0][0] > 0:
            raise ValueError(f"Cannot sample from a SumTree whose total is {self.total}")
        remaining = np.array(values, dtype=np.float64).reshape(-1)  # a copy, updated in place
        k, branching = remaining.shape[0], self.branching
        if self.depth == 0:
            return np.zeros(k, dtype=np.int64)
        # The child chosen at each level is the first whose cumulative sum exceeds the target
        # (zero-mass children are skipped automatically), or the last child if none does
        # (rounding put the target past the end); the target then drops by the mass of the
        # children left of it. Cumulative sums never decrease, so "first exceeding" is the
        # count of those <= the target (a searchsorted, or an argmax of "exceeds").
        # Level 0: every target starts at the root, whose children are one row for all.
        root_children = self._sums[1]
        cumulative = np.add.accumulate(root_children)
        choice = np.minimum(np.searchsorted(cumulative, remaining, side="right"), branching - 1)
        remaining -= (cumulative - root_children).take(choice)
        nodes = choice
        target = remaining[:, None]  # a view: follows the in-place updates
        row_starts = np.arange(0, k * branching, branching)
        for rows in self._sum_rows[1 : self.depth]:
            children = rows.take(nodes, axis=0)  # (k, branching)
            cumulative = np.add.accumulate(children, axis=1)
            past = cumulative > target
            past[:, -1] = True
            choice = past.argmax(axis=1)
            remaining -= (cumulative - children).ravel().take(row_starts + choice)
            nodes *= branching
            nodes += choice
        empty = self._sums[self.depth][nodes] <= 0
        if empty.any():
            # Only after a rounding overshoot into trailing empty leaves: map those targets to
            # the last leaf with mass below the overshoot (exact, O(capacity), very rare).
            leaves = self._sums[self.depth][: self.capacity]
            last_nonempty = np.flatnonzero(leaves > 0)
            order = np.searchsorted(
                np.cumsum(leaves[last_nonempty]), np.asarray(values)[empty], side="right"
            )
            nodes[empty] = last_nonempty[np.minimum(order, len(last_nonempty) - 1)]
        return nodes

    def sample(self, batch_size: int, rng: np.random.Generator | None = None) -> np.ndarray:
        """Stratified proportional sampling: one draw from each of ``batch_size`` equal segments.

        Leaf ``j`` is drawn with probability ``value[j] / total`` (marginally, per draw).

        :param batch_size: number of indices to draw.
        :param rng: random generator; ``None`` uses the global ``np.random`` state (which
            Stable-Baselines3 seeds through ``set_random_seed``).
        :return: leaf indices, shape ``(batch_size,)``.
        """
        uniform = rng.random(batch_size) if rng is not None else np.random.random(batch_size)  # noqa: NPY002  (SB3 seeds the global RNG)
        targets = (np.arange(batch_size, dtype=np.float64) + uniform) * (self.total / batch_size)
        return self.find_prefix_sum(targets)
