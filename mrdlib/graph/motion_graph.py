"""``MotionGraph``: a clip bank, Algorithm 1's edges, pruning, and saving (npz + json, no pickle).

Nodes of the graph are a subset ``nodes`` of the bank's clips (all of them after ``build``, the
largest strongly connected component after ``prune``); ``edges`` are numbered in node space
(``edges.src[e]`` is a position in ``nodes``). The bank keeps its source takes so a loaded graph
can still stitch motion.
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import DataError, MrdError
from ..io_utils import atomic_path, atomic_write_text
from ..motion import Motion
from .bank import ClipBank
from .edges import Edges, GraphConfig, build_edges
from .prune import GraphStats, induced_edges, largest_scc

FORMAT = "mrdlib.motion_graph/1"


@dataclass
class MotionGraph:
    """A motion graph over ``bank`` (see module doc). ``parent`` is the graph it was pruned from."""

    bank: ClipBank
    nodes: np.ndarray
    edges: Edges
    config: GraphConfig
    parent: "MotionGraph | None" = None
    stats_before: GraphStats | None = None

    @classmethod
    def build(cls, bank: ClipBank, config: GraphConfig | None = None) -> "MotionGraph":
        """All clips as nodes, edges by Algorithm 1 (``edges.build_edges``)."""
        config = config or GraphConfig()
        return cls(bank, np.arange(len(bank)), build_edges(bank, config), config)

    def prune(self) -> "MotionGraph":
        """The subgraph on the largest strongly connected component (``parent`` = self).
        Raises MrdError when no component holds a cycle (loosen the thresholds)."""
        keep = largest_scc(len(self.nodes), self.edges)
        if not keep.any():
            raise MrdError(f"MotionGraph.prune: no strongly connected component with a cycle among "
                           f"{len(self.nodes)} clips and {len(self.edges)} edges; expected at "
                           "least one; loosen GraphConfig (min_joints lower, floors higher) or add "
                           "takes")
        edges, old = induced_edges(self.edges, keep)
        return MotionGraph(self.bank, self.nodes[old], edges, self.config, parent=self,
                           stats_before=self.stats())

    # ---- views --------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.nodes)

    @property
    def emb(self) -> np.ndarray:
        """(n, E) embeddings of the nodes."""
        if self.bank.emb is None:
            raise MrdError("MotionGraph.emb: the clip bank has no embeddings; build it from "
                           "ClipBank.embed(motion_fn) or with_embeddings(emb)")
        return self.bank.emb[self.nodes]

    def stats(self) -> GraphStats:
        return GraphStats.of(len(self.nodes), self.edges)

    @property
    def kept_fraction(self) -> float:
        """Nodes kept by pruning / nodes before (1.0 for an unpruned graph)."""
        before = self.stats_before.n_nodes if self.stats_before is not None else len(self.nodes)
        return len(self.nodes) / max(before, 1)

    def natural_next(self) -> np.ndarray:
        """(n,) node reached by the natural edge out of each node, or -1."""
        out = np.full(len(self.nodes), -1, np.int64)
        out[self.edges.src[self.edges.natural]] = self.edges.dst[self.edges.natural]
        return out

    def with_embeddings(self, emb) -> "MotionGraph":
        """The same graph with bank embeddings replaced (``emb`` for all bank clips)."""
        return MotionGraph(self.bank.with_embeddings(emb), self.nodes, self.edges, self.config,
                           self.parent, self.stats_before)

    # ---- saving -------------------------------------------------------------------------------
    def save(self, path) -> str:
        """Write ``path`` (.npz arrays) and ``path`` with .json (config, names, stats).
        Returns the npz path. No pickle: arrays only, loaded with ``allow_pickle=False``."""
        path = os.fspath(path)
        base = path[:-4] if path.endswith(".npz") else path
        b = self.bank
        lengths = np.array([len(t) for t in b.takes], np.int64)
        arrays = {
            "take_rotations": np.concatenate([t.rotations for t in b.takes]),
            "take_root": np.concatenate([t.root for t in b.takes]),
            "take_lengths": lengths, "take": b.take, "start": b.start, "stop": b.stop,
            "head_pos": b.head_pos, "head_vel": b.head_vel, "tail_pos": b.tail_pos,
            "tail_vel": b.tail_vel, "nodes": self.nodes, "src": self.edges.src,
            "dst": self.edges.dst, "cost": self.edges.cost, "natural": self.edges.natural,
        }
        if b.emb is not None:
            arrays["emb"] = b.emb
        with atomic_path(base + ".npz") as tmp:
            with open(tmp, "wb") as f:
                np.savez_compressed(f, **arrays)
        meta = {"format": FORMAT, "config": asdict(self.config), "names": list(b.names),
                "fps": float(b.takes[0].fps), "segmentation": b.segmentation,
                "clip_len": b.clip_len, "stats": self.stats().as_dict(),
                "stats_before": None if self.stats_before is None else self.stats_before.as_dict()}
        atomic_write_text(base + ".json", json.dumps(meta, indent=1))
        return base + ".npz"

    @classmethod
    def load(cls, path) -> "MotionGraph":
        """Inverse of ``save`` (``parent`` is not stored; ``stats_before`` is)."""
        path = os.fspath(path)
        base = path[:-4] if path.endswith(".npz") else path
        for p in (base + ".npz", base + ".json"):
            if not os.path.exists(p):
                raise DataError(f"{p}: motion graph file not found (expected {base}.npz and .json "
                                "written by MotionGraph.save)")
        meta = json.loads(open(base + ".json").read())
        if meta.get("format") != FORMAT:
            raise DataError(f"{base}.json: expected format {FORMAT!r}, "
                            f"found {meta.get('format')!r}")
        with np.load(base + ".npz", allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        bounds = np.r_[0, np.cumsum(a["take_lengths"])]
        takes = [Motion(a["take_rotations"][s:e], a["take_root"][s:e], meta["fps"],
                        {"name": n}) for s, e, n in zip(bounds[:-1], bounds[1:], meta["names"])]
        bank = ClipBank(takes=takes, take=a["take"], start=a["start"], stop=a["stop"],
                        head_pos=a["head_pos"], head_vel=a["head_vel"], tail_pos=a["tail_pos"],
                        tail_vel=a["tail_vel"], emb=a.get("emb"), segmentation=meta["segmentation"],
                        clip_len=int(meta["clip_len"]), names=tuple(meta["names"]))
        sb = meta.get("stats_before")
        return cls(bank, a["nodes"], Edges(a["src"], a["dst"], a["cost"], a["natural"]),
                   GraphConfig(**meta["config"]), None,
                   None if sb is None
                   else GraphStats(**{**sb, "degree_hist": tuple(sb["degree_hist"])}))
