"""Array-backed sum tree (with a companion min tree) for proportional prioritized replay.

Classes:
    SumTree: leaf priorities in a flat binary heap; O(log n) batch updates and batch
        prefix-sum search, vectorised over the batch with NumPy (the only Python loop is
        over tree levels).

Reference: Schaul et al., "Prioritized Experience Replay", ICLR 2016, Sec. 3.3 and Appendix B.2.1
(proportional variant, sum-tree, stratified sampling).
"""

from __future__ import annotations

import numpy as np

__all__ = ["SumTree"]


class SumTree:
    """Sum tree over ``capacity`` non-negative leaf values, plus a min tree over the same leaves.

    The tree is a flat array of ``2 * n_leaves`` nodes (``n_leaves`` = ``capacity`` rounded up
    to a power of two); node ``i`` has children ``2 i`` and ``2 i + 1``, the root is node 1 and
    leaf ``j`` is node ``n_leaves + j``. Unused leaves hold 0 in the sum tree and ``inf`` in the
    min tree, so they are never sampled and never are the minimum.

    :param capacity: number of leaves (transitions) the tree can index.
    :raises ValueError: if ``capacity`` is not a positive integer.

    Example:
        >>> import numpy as np
        >>> tree = SumTree(4)
        >>> tree.update(np.array([0, 1, 2, 3]), np.array([1.0, 0.0, 3.0, 0.0]))
        >>> tree.total, tree.min
        (4.0, 0.0)
        >>> tree.find_prefix_sum(np.array([0.5, 1.0, 3.9])).tolist()
        [0, 2, 2]
    """

    def __init__(self, capacity: int) -> None:
        if not isinstance(capacity, (int, np.integer)) or isinstance(capacity, bool) or capacity < 1:
            raise ValueError(f"SumTree capacity must be a positive integer, got {capacity!r}")
        self.capacity = int(capacity)
        self._n_leaves = 1 << (self.capacity - 1).bit_length()
        self._depth = self._n_leaves.bit_length() - 1  # number of edges from root to a leaf
        self._sum = np.zeros(2 * self._n_leaves, dtype=np.float64)
        self._min = np.full(2 * self._n_leaves, np.inf, dtype=np.float64)

    @property
    def total(self) -> float:
        """Sum of all leaf values."""
        return float(self._sum[1])

    @property
    def min(self) -> float:
        """Smallest value among leaves that were ever set (``inf`` if none)."""
        return float(self._min[1])

    def __len__(self) -> int:
        return self.capacity

    def __getitem__(self, indices: np.ndarray | int) -> np.ndarray:
        """Leaf values at ``indices``."""
        return self._sum[np.asarray(indices) + self._n_leaves]

    def clear(self) -> None:
        """Set every leaf back to empty (0 in the sum tree, ``inf`` in the min tree)."""
        self._sum.fill(0.0)
        self._min.fill(np.inf)

    def update(self, indices: np.ndarray, values: np.ndarray | float) -> None:
        """Set leaf ``indices[k]`` to ``values[k]`` and refresh every ancestor.

        Ancestors are recomputed from their children (not patched with deltas), so repeated
        indices in one call are safe: the last value written to a leaf wins.

        :param indices: leaf indices in ``[0, capacity)``, shape ``(k,)``.
        :param values: non-negative finite values, shape ``(k,)`` or a scalar.
        :raises ValueError: on an index out of range or a negative / non-finite value.
        """
        indices = np.asarray(indices, dtype=np.int64).reshape(-1)
        values = np.asarray(values, dtype=np.float64)
        if indices.size == 0:
            return
        if indices.min() < 0 or indices.max() >= self.capacity:
            bad = indices[(indices < 0) | (indices >= self.capacity)][0]
            raise ValueError(f"SumTree index must be in [0, {self.capacity}), got {int(bad)}")
        if not np.all(np.isfinite(values)) or np.any(values < 0):
            bad_values = values.reshape(-1)
            bad = bad_values[~np.isfinite(bad_values) | (bad_values < 0)][0]
            raise ValueError(f"SumTree values must be finite and >= 0, got {float(bad)}")

        nodes = indices + self._n_leaves
        self._sum[nodes] = values
        self._min[nodes] = values
        if nodes.size == 1:
            # Scalar fast path (one env adding one transition per step): plain float arithmetic
            # on the level walk is several times cheaper than tiny NumPy calls per level.
            node = int(nodes[0]) >> 1
            total, mins = self._sum, self._min
            while node >= 1:
                left = 2 * node
                total[node] = total[left] + total[left + 1]
                mins[node] = min(mins[left], mins[left + 1])
                node >>= 1
            return
        nodes = np.unique(nodes >> 1)
        for _ in range(self._depth):
            left = 2 * nodes
            self._sum[nodes] = self._sum[left] + self._sum[left + 1]
            self._min[nodes] = np.minimum(self._min[left], self._min[left + 1])
            # nodes stays sorted, so de-duplicating parents only needs neighbour comparison
            parents = nodes >> 1
            keep = np.empty(parents.shape, dtype=bool)
            keep[0] = True
            np.not_equal(parents[1:], parents[:-1], out=keep[1:])
            nodes = parents[keep]

    def find_prefix_sum(self, values: np.ndarray) -> np.ndarray:
        """For each ``u`` in ``values``, the leaf ``j`` with ``cumsum[j-1] <= u < cumsum[j]``.

        Every returned leaf has a strictly positive value (floating-point overshoot past the
        last non-empty leaf is clamped to it), provided ``total > 0``.

        :param values: prefix sums in ``[0, total)``, shape ``(k,)``.
        :return: leaf indices, shape ``(k,)``, dtype int64.
        :raises ValueError: if the tree is empty (``total == 0``).
        """
        if not self._sum[1] > 0:
            raise ValueError(f"Cannot sample from a SumTree whose total is {self.total}")
        remaining = np.asarray(values, dtype=np.float64).copy()
        nodes = np.ones(remaining.shape, dtype=np.int64)
        for _ in range(self._depth):
            left = 2 * nodes
            left_sum = self._sum[left]
            go_right = (remaining >= left_sum) & (self._sum[left + 1] > 0)
            remaining -= np.where(go_right, left_sum, 0.0)
            nodes = left + go_right
        return nodes - self._n_leaves

    def sample(self, batch_size: int, rng: np.random.Generator | None = None) -> np.ndarray:
        """Stratified proportional sampling: one draw from each of ``batch_size`` equal segments.

        Leaf ``j`` is drawn with probability ``value[j] / total`` (marginally, per draw).

        :param batch_size: number of indices to draw.
        :param rng: random generator; ``None`` uses the global ``np.random`` state (which
            Stable-Baselines3 seeds through ``set_random_seed``).
        :return: leaf indices, shape ``(batch_size,)``.
        """
        uniform = rng.random(batch_size) if rng is not None else np.random.random(batch_size)
        total = self.total
        targets = (np.arange(batch_size, dtype=np.float64) + uniform) * (total / batch_size)
        return self.find_prefix_sum(targets)
