"""Fréchet distance and diversity of feature sets, normalised by the ground-truth pool
(the evaluation protocol: normalisation, FID, diversity); ``quality_metrics`` gives FID_k, FID_g,
Div_k, Div_g.

    normalise:  F' = (F - mu_gt) / (sigma_gt + 1e-10)       population std (ddof 0) of the GT pool
    FID       = |mu_1 - mu_2|^2 + tr S_1 + tr S_2 - 2 tr sqrtm(S_1 S_2)     (no clamp at 0)
    Div       = mean over unordered pairs of the generated set of ||F'_a - F'_b||

S are ``np.cov`` (ddof 1) of the normalised sets; when sqrtm is not finite both covariances get
``1e-5 I`` and it is retried; the real part is kept. All in float64.
"""
from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg
from scipy.spatial.distance import pdist

from ..errors import DataError
from .cache import DEFAULT_CACHE, FeatureCache
from .geometric import geometric_features
from .kinetic import kinetic_features
from .protocols import as_joint_list, get_protocol, resample_joints

NORMALISE_EPS = 1e-10
SQRTM_RETRY_EPS = 1e-5
FEATURE_FUNCTIONS = {"kinetic": kinetic_features, "geometric": geometric_features}


def normalise(features, ground_truth_features) -> np.ndarray:
    """(N, D) features scaled by the ground-truth pool's (M, D) mean and population std."""
    gt = np.asarray(ground_truth_features, dtype=np.float64)
    mu, sigma = gt.mean(axis=0), gt.std(axis=0)
    return (np.asarray(features, dtype=np.float64) - mu) / (sigma + NORMALISE_EPS)


def _as_set(name: str, features) -> np.ndarray:
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2 or len(f) < 2:
        raise DataError(f"{name}: expected a (N, D) feature set with N >= 2 (a covariance needs "
                        f"two samples), found shape {f.shape}")
    if not np.isfinite(f).all():
        raise DataError(f"{name}: expected finite features, found NaN/inf")
    return f


def fid(generated_features, ground_truth_features) -> float:
    """Fréchet distance between two (N, D) and (M, D) feature sets (already normalised)."""
    f1 = _as_set("generated_features", generated_features)
    f2 = _as_set("ground_truth_features", ground_truth_features)
    if f1.shape[1] != f2.shape[1]:
        raise DataError(f"fid: expected feature sets of one dimension, found {f1.shape[1]} and "
                        f"{f2.shape[1]}")
    mu1, mu2 = f1.mean(axis=0), f2.mean(axis=0)
    s1, s2 = np.cov(f1, rowvar=False), np.cov(f2, rowvar=False)
    with warnings.catch_warnings():        # singular covariances are expected (features 5 = 6)
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        covmean = scipy.linalg.sqrtm(s1 @ s2)
        if not np.isfinite(covmean).all():
            offset = np.eye(len(s1)) * SQRTM_RETRY_EPS
            covmean = scipy.linalg.sqrtm((s1 + offset) @ (s2 + offset))
    covmean = np.real(covmean)
    diff = mu1 - mu2
    return float(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * np.trace(covmean))


def diversity(features) -> float:
    """Mean Euclidean distance over all unordered pairs of an (N, D) set, N >= 2."""
    f = _as_set("features", features)
    return float(pdist(f, metric="euclidean").mean())


def _map(fn, items, n_jobs: int) -> list:
    """``[fn(x) for x in items]``, on ``n_jobs`` threads when > 1 (numpy releases the GIL in its
    array loops; each sequence is independent, so the result does not depend on ``n_jobs``)."""
    if n_jobs <= 1 or len(items) < 2:
        return [fn(x) for x in items]
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(max_workers=n_jobs) as pool:
        return list(pool.map(fn, items))


def feature_matrix(sequences, kind: str, fps: float = 60, protocol: str = "bailando",
                   cache: FeatureCache | None = DEFAULT_CACHE, digests=None,
                   n_jobs: int = 1) -> np.ndarray:
    """Stack the ``kind`` ("kinetic" or "geometric") features of validated sequences -> (N, D).

    Each sequence is looked up in ``cache`` first (``cache=None`` recomputes); the missing ones
    are computed on ``n_jobs`` threads. ``digests``: the sequences' ``FeatureCache.digest``
    values, when already known.
    """
    fn = FEATURE_FUNCTIONS[kind]
    name = get_protocol(protocol).name
    compute = lambda s: fn(s, fps=fps, protocol=name)  # noqa: E731
    sequences = list(sequences)
    if cache is None:
        return np.stack(_map(compute, sequences, n_jobs))
    digests = digests or [cache.digest(s) for s in sequences]
    keys = [cache.key(s, kind, fps, name, d) for s, d in zip(sequences, digests)]
    values = [cache.get(k) for k in keys]
    missing = [i for i, v in enumerate(values) if v is None]
    for i, v in zip(missing, _map(compute, [sequences[i] for i in missing], n_jobs)):
        values[i] = cache.put(keys[i], v)
    return np.stack(values)


#: Frames each sequence needs, at its own rate (features of one frame are meaningless).
MIN_FRAMES = 2


def prepare_sequences(sequences, name: str, fps: float, protocol: str = "bailando",
                      max_frames: int | None = None) -> tuple[list[np.ndarray], float]:
    """Validate sequences and bring them to the protocol's sets: a published protocol resamples
    to its native rate (30 fps output is upsampled to 60 for Bailando's), then the first
    ``max_frames`` frames are kept. Returns (sequences, fps)."""
    proto = get_protocol(protocol)
    # a feature needs a velocity: two frames (one frame, resampled to 60 fps, gave FID_g 1e20)
    seqs = as_joint_list(sequences, name, min_frames=MIN_FRAMES)
    if max_frames is not None and not (isinstance(max_frames, (int, np.integer))
                                       and not isinstance(max_frames, bool)
                                       and max_frames >= MIN_FRAMES):
        raise DataError(f"max_frames: expected None or an integer >= {MIN_FRAMES}, found "
                        f"{max_frames!r}")
    if proto.comparable and fps != proto.native_fps:
        seqs = [resample_joints(s, fps, proto.native_fps) for s in seqs]
        fps = proto.native_fps
    if max_frames is not None:
        seqs = [s[:max_frames] for s in seqs]
    return seqs, fps


def quality_metrics(generated, ground_truth, *, fps: float = 60, protocol: str = "bailando",
                    max_frames: int | None = None, cache: FeatureCache | None = DEFAULT_CACHE,
                    n_jobs: int = 1) -> dict[str, float]:
    """FID_k, FID_g, Div_k, Div_g of a generated set against a ground-truth pool.

    generated, ground_truth: lists of (T_i, J, 3) joint arrays (lengths may differ; one J for all),
        at ``fps``; each set needs at least two sequences.
    max_frames: keep only the first frames of each *generated* sequence (Bailando: 1200 at 60 fps).
    Both sets are normalised by the ground-truth pool; the pool's features are cached per sequence.
    n_jobs: threads for featurising a cold pool (they help only when the cores are free).
    """
    gen, gen_fps = prepare_sequences(generated, "generated", fps, protocol, max_frames)
    gt, gt_fps = prepare_sequences(ground_truth, "ground_truth", fps, protocol)
    if gen[0].shape[1] != gt[0].shape[1]:
        raise DataError(f"quality_metrics: expected one joint count, found {gen[0].shape[1]} "
                        f"(generated) and {gt[0].shape[1]} (ground_truth)")
    out = {}
    d_gt = d_gen = None
    if cache is not None:                                  # hash each sequence once, not per kind
        d_gt = [cache.digest(s) for s in gt]
        d_gen = [cache.digest(s) for s in gen]
    for kind, tag in (("kinetic", "k"), ("geometric", "g")):
        f_gt = feature_matrix(gt, kind, gt_fps, protocol, cache, d_gt, n_jobs)
        f_gen = feature_matrix(gen, kind, gen_fps, protocol, cache, d_gen, n_jobs)
        gen_n, gt_n = normalise(f_gen, f_gt), normalise(f_gt, f_gt)
        out[f"FID_{tag}"] = fid(gen_n, gt_n)
        out[f"Div_{tag}"] = diversity(gen_n)
    return {k: out[k] for k in ("FID_k", "FID_g", "Div_k", "Div_g")}
