"""The order in which a Gauss-Seidel master steps the components, from the connection graph.

Rule (documented in ssp/README.md):

1. an edge A -> B for every connection from an output of A to an input of B;
2. the strongly connected components of that graph (cycles: feedback loops, algebraic or not)
   are stepped in topological order: a component steps after every component it takes an
   input from, unless they are on a cycle together; ties go to the component that comes first
   in the SSD;
3. inside a cycle, SSD document order: the cycle is broken in front of its first member, which
   steps with the outputs the later members had at t_k (those connections act with a one-step
   delay; nothing is iterated, so an algebraic loop is not solved, only broken);
4. an explicit ``order="a,b,c"`` in the master annotation overrides all of this (it must name
   every component once).

Jacobi needs no order: every component steps with the outputs of t_k.
"""
from __future__ import annotations

from typing import Iterable, Sequence


def strongly_connected(nodes: Sequence[str], edges: Iterable[tuple[str, str]]) -> list[list[str]]:
    """Tarjan's strongly connected components of a directed graph, each in ``nodes`` order."""
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    for a, b in edges:
        if b not in succ[a]:
            succ[a].append(b)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:  # recursion depth <= number of components (small systems)
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in succ[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            pos = {n: i for i, n in enumerate(nodes)}
            out.append(sorted(comp, key=pos.__getitem__))

    for n in nodes:
        if n not in index:
            visit(n)
    return out


def step_order(nodes: Sequence[str], edges: Iterable[tuple[str, str]],
               explicit: Sequence[str] = ()) -> list[str]:
    """The Gauss-Seidel stepping order of ``nodes`` (the module's rule).

    Parameters
    ----------
    nodes : sequence of str
        Component names in SSD document order.
    edges : iterable of (str, str)
        (source component, destination component) of every connection.
    explicit : sequence of str, optional
        An order given by the user; must be a permutation of ``nodes``.

    Raises
    ------
    ValueError
        If ``explicit`` is not a permutation of ``nodes``.
    """
    if explicit:
        if sorted(explicit) != sorted(nodes):
            missing = [n for n in nodes if n not in explicit]
            raise ValueError(f"order {','.join(explicit)!r} must name every component once "
                             f"(components: {', '.join(nodes)}; missing: {', '.join(missing) or 'none'})")
        return list(explicit)
    edges = [(a, b) for a, b in edges if a != b]
    sccs = strongly_connected(nodes, edges)
    pos = {n: i for i, n in enumerate(nodes)}
    of = {n: k for k, comp in enumerate(sccs) for n in comp}
    preds: dict[int, set[int]] = {k: set() for k in range(len(sccs))}
    for a, b in edges:
        if of[a] != of[b]:
            preds[of[b]].add(of[a])
    done: set[int] = set()
    order: list[str] = []
    while len(done) < len(sccs):
        ready = [k for k in range(len(sccs)) if k not in done and preds[k] <= done]
        k = min(ready, key=lambda i: pos[sccs[i][0]])
        done.add(k)
        order.extend(sccs[k])
    return order
