"""The course's figures: pure functions of the library's results that return matplotlib objects,
so notebooks call them instead of drawing by hand (and a widget can wrap the same function).
"""
from __future__ import annotations

import numpy as np


def draw_pruning(graph, ax=None, max_nodes: int = 400, seed: int = 0):
    """Figure 4 of the paper: the graph before pruning, removed nodes red, kept nodes blue, edges
    green. ``graph`` is a pruned ``MotionGraph`` (its ``parent`` holds the unpruned one). Node
    positions: networkx's spring layout (seeded); at most ``max_nodes`` nodes are drawn (an evenly
    spaced subset). Returns the matplotlib Axes."""
    import matplotlib.pyplot as plt
    import networkx as nx

    full = graph.parent if graph.parent is not None else graph
    kept = np.zeros(len(full.bank), bool)
    kept[graph.nodes] = True
    kept = kept[full.nodes]
    n = len(full.nodes)
    show = np.unique(np.linspace(0, n - 1, min(n, max_nodes)).astype(int))
    mask = np.zeros(n, bool)
    mask[show] = True
    e = full.edges.subset(mask[full.edges.src] & mask[full.edges.dst])
    g = nx.DiGraph()
    g.add_nodes_from(show.tolist())
    g.add_edges_from(zip(e.src.tolist(), e.dst.tolist()))
    pos = nx.spring_layout(g, seed=seed, k=1.5 / np.sqrt(max(len(show), 1)))
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 6))
    nx.draw_networkx_edges(g, pos, ax=ax, edge_color="tab:green", alpha=0.35, width=0.6,
                           arrows=False)
    colors = ["tab:blue" if kept[i] else "tab:red" for i in g.nodes]
    nx.draw_networkx_nodes(g, pos, ax=ax, node_color=colors, node_size=18, linewidths=0)
    n_kept = int(kept[show].sum())
    ax.set_title(f"Motion graph before pruning: {n_kept} kept (blue), "
                 f"{len(show) - n_kept} removed (red)")
    ax.set_axis_off()
    return ax
