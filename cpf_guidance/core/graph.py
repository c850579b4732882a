"""The coordination graph: an undirected graph over aircraft ids, its Laplacian and λ2.

L = D − A (MATH.md, Section III). Consensus needs a connected graph, i.e. λ2(L) > 0 (the
algebraic connectivity); :func:`check_connected` refuses anything else with a message that
names the components.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Graph", "GraphError", "complete", "ring", "chain", "star"]


class GraphError(ValueError):
    """A topology that consensus cannot run on."""


@dataclass(frozen=True)
class Graph:
    """Undirected simple graph. ``nodes`` are aircraft ids; ``edges`` pairs of them."""

    nodes: tuple[int, ...]
    edges: tuple[tuple[int, int], ...]

    def __post_init__(self) -> None:
        if len(set(self.nodes)) != len(self.nodes):
            raise GraphError(f"duplicate aircraft ids in {self.nodes}")
        known = set(self.nodes)
        seen: set[frozenset[int]] = set()
        norm = []
        for a, b in self.edges:
            if a not in known or b not in known:
                raise GraphError(f"edge ({a}, {b}) names an aircraft that is not in the team")
            if a == b:
                raise GraphError(f"edge ({a}, {b}) is a self-loop")
            key = frozenset((a, b))
            if key in seen:
                raise GraphError(f"edge ({a}, {b}) is listed twice")
            seen.add(key)
            norm.append((min(a, b), max(a, b)))
        object.__setattr__(self, "edges", tuple(norm))

    def neighbours(self, node: int) -> tuple[int, ...]:
        out = [b for a, b in self.edges if a == node] + [a for a, b in self.edges if b == node]
        return tuple(sorted(out))

    def laplacian(self) -> np.ndarray:
        idx = {n: k for k, n in enumerate(self.nodes)}
        lap = np.zeros((len(self.nodes), len(self.nodes)))
        for a, b in self.edges:
            i, j = idx[a], idx[b]
            lap[i, j] -= 1.0
            lap[j, i] -= 1.0
            lap[i, i] += 1.0
            lap[j, j] += 1.0
        return lap

    def algebraic_connectivity(self) -> float:
        """λ2(L); 0 for a disconnected graph (and for a single node)."""
        if len(self.nodes) < 2:
            return 0.0
        return float(np.sort(np.linalg.eigvalsh(self.laplacian()))[1])

    def components(self) -> list[list[int]]:
        left = set(self.nodes)
        comps = []
        while left:
            stack = [min(left)]
            comp = set()
            while stack:
                n = stack.pop()
                if n in comp:
                    continue
                comp.add(n)
                stack.extend(m for m in self.neighbours(n) if m not in comp)
            comps.append(sorted(comp))
            left -= comp
        return comps

    def check_connected(self) -> float:
        """λ2 if the graph is connected; raises :class:`GraphError` naming the parts if not."""
        if len(self.nodes) < 2:
            return 0.0
        comps = self.components()
        if len(comps) > 1:
            parts = " | ".join(",".join(map(str, c)) for c in comps)
            raise GraphError(f"topology is disconnected: {len(comps)} separate groups ({parts})")
        return self.algebraic_connectivity()


def complete(nodes: tuple[int, ...]) -> Graph:
    return Graph(nodes, tuple((a, b) for k, a in enumerate(nodes) for b in nodes[k + 1:]))


def chain(nodes: tuple[int, ...]) -> Graph:
    return Graph(nodes, tuple(zip(nodes[:-1], nodes[1:])))


def ring(nodes: tuple[int, ...]) -> Graph:
    if len(nodes) < 3:
        return chain(nodes)
    return Graph(nodes, tuple(zip(nodes, nodes[1:] + nodes[:1])))


def star(nodes: tuple[int, ...]) -> Graph:
    return Graph(nodes, tuple((nodes[0], b) for b in nodes[1:]))
