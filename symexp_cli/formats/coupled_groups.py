"""Coupling components: which robots must be solved together (paper section III-D, decoupling).

Robots ``a`` and ``b`` are *coupled* when their future masks come within ``d_ab``; the components of that
graph are the groups of a joint game and the splits of the joint controller's lookup. One labelling serves
the composition, the numpy-only loader ``joint_file`` and the verifier, so it needs nothing but numpy; its plain
loops are also what the numba kernels compile (``numba.njit(component_labels)``).
"""

from __future__ import annotations

import numpy as np


def component_labels(coupled, present, labels):
    """Label the present robots by connected component of the coupling graph; returns the count.

    ``coupled``: bool ``(n, n)``, read above the diagonal (``coupled[a, b]`` for ``a < b``); ``present``: bool
    ``(n,)``, robots not present are not in the graph and get label -1; ``labels``: int ``(n,)``, written.
    Components are numbered in order of their smallest member.

    >>> labels = np.empty(4, np.int64)
    >>> c = np.zeros((4, 4), bool); c[0, 2] = True
    >>> component_labels(c, np.array([True, True, True, False]), labels), labels.tolist()
    (2, [0, 1, 0, -1])
    """
    n = present.shape[0]
    parent = np.arange(n)
    for a in range(n):
        if not present[a]:
            continue
        for b in range(a + 1, n):
            if present[b] and coupled[a, b]:
                ra = a
                while parent[ra] != ra:
                    ra = parent[ra]
                rb = b
                while parent[rb] != rb:
                    rb = parent[rb]
                if ra != rb:
                    parent[max(ra, rb)] = min(ra, rb)
    count = 0
    labels[:] = -1
    for a in range(n):
        if not present[a]:
            continue
        root = a
        while parent[root] != root:
            root = parent[root]
        if labels[root] < 0:
            labels[root] = count
            count += 1
        labels[a] = labels[root]
    return count


def components(coupled, present) -> list[list[int]]:
    """The components of ``component_labels`` as sorted lists of robot indices, by smallest member."""
    labels = np.empty(len(present), dtype=np.int64)
    count = component_labels(np.asarray(coupled, bool), np.asarray(present, bool), labels)
    return [np.nonzero(labels == c)[0].tolist() for c in range(count)]
