"""How hard is preset ``walas12``'s Kinect world? The paper's features + an RBF SVM on it.

Generates the streams in memory (no files) at the paper's scale: 12 terrains × 4 sessions
(lights alternating by session, as in preset walas12: daylight, fluorescent, ...) × 21 spots
= 84 patches per terrain (``--sessions 7 --spots 12`` is the preset's own paper layout),
computes per spot

- depth (seed 000 Eq. 1): the patch of the cloud around the optical axis; normal at its
  centroid from the points within 5 cm; centroid moved to the origin and the patch rotated so
  the normal points up; one least-squares plane refit of the 10×10 cm patch stands in for
  the ICP alignment against the ground plane; then std(X), std(Y), std(Z) and the std of the
  normal components (PCA over the neighbours within 1 cm, cKDTree) → 6 values;
- vision (Eq. 3): the RGB pixels the depth patch projects to (the camera is registered),
  HSV with cv2, mean and variance of H and S, 10-bin histograms of H and S → 24 values;

and scores ``make_pipeline(StandardScaler(), SVC(kernel="rbf"))`` tuned by GridSearchCV over
C and gamma with

- grouped cross-validation: leave one session index out (train on 3 sessions of every
  terrain, test on the 4th; the inner grid search is grouped too), so no two spots of one
  session are ever split between train and test;
- for reference, the paper's 60 training / 24 test patches per terrain, drawn at random,
  and the preset's split (the last 2 sessions of every terrain are test: 60/24 with
  ``--sessions 7 --spots 12``).

Prints accuracy, macro precision and macro recall for depth and vision, and the confusion
matrices (rows = true class, numbered as the paper's Fig. 2). Target (Table 1): depth ≈ 0.48,
vision ≈ 0.66.

Run: ``.venv/bin/python benchmarks/calibrate_walas12_vision.py [--seed N] [--sessions 4]
[--spots 21] [--jobs 2] [--save benchmarks/out/walas12_vision.npz] [--load FILE]``
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from sklearn.metrics import confusion_matrix, precision_recall_fscore_support
from sklearn.model_selection import (
    GridSearchCV,
    GroupKFold,
    LeaveOneGroupOut,
    StratifiedKFold,
    train_test_split,
)
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from terrainctl.core.terrains import ABBREV, TERRAINS
from terrainctl.synthetic.walas12_vision import FOCAL_PX, LIGHTS, RGB_H, RGB_W, vision_session

F64 = NDArray[np.float64]
PATCH_HALF_M = 0.05  # m, the 10×10 cm patch
NORMAL_RADIUS_M = 0.05  # m, radius of the patch normal
FEATURE_RADIUS_M = 0.01  # m, radius of the per-point normals
MAX_NORMALS = 2000  # per-point normals on at most this many patch points (random subset)
GRID = {
    "svc__C": [1, 10, 100, 1000, 10000],
    "svc__gamma": [0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0],
}


def pca_normals(cloud: F64, queries: F64, radius: float) -> F64:
    """Unit normals (Q, 3) at ``queries``: smallest-eigenvalue axis of the covariance of the
    ``cloud`` points within ``radius`` (≥ 3 neighbours, else NaN), pointing to +z."""
    pairs = cKDTree(queries).sparse_distance_matrix(cKDTree(cloud), radius, output_type="ndarray")
    owner, p = pairs["i"], cloud[pairs["j"]]
    q = len(queries)
    counts = np.bincount(owner, minlength=q)
    s1 = np.stack([np.bincount(owner, p[:, a], q) for a in range(3)], -1)
    s2 = np.stack([np.stack([np.bincount(owner, p[:, a] * p[:, b], q) for b in range(3)], -1)
                   for a in range(3)], -2)  # fmt: skip
    n = np.maximum(counts, 1)[:, None]
    mean = s1 / n
    cov = s2 / n[..., None] - mean[:, :, None] * mean[:, None, :]
    normal = np.linalg.eigh(cov)[1][:, :, 0]
    normal *= np.where(normal[:, 2:3] < 0, -1.0, 1.0)
    normal[counts < 3] = np.nan
    return normal


def _level(points: F64, normal: F64, centroid: F64) -> F64:
    """Points moved so ``centroid`` is the origin and rotated so ``normal`` is +z (x stays
    as close to the camera's x axis as possible)."""
    e1 = np.array([1.0, 0.0, 0.0]) - normal[0] * normal
    e1 /= np.linalg.norm(e1)
    rot = np.stack([e1, np.cross(normal, e1), normal])
    return np.asarray((points - centroid) @ rot.T, dtype=np.float64)


def _up(normal: F64, towards: F64) -> F64:
    return normal if normal @ towards > 0 else -normal


def depth_features(cloud: NDArray[np.float32], rng: np.random.Generator) -> tuple[F64, F64]:
    """(Eq. 1 features (6,), the patch points (M, 3) in the camera frame)."""
    pts = cloud[np.isfinite(cloud).all(axis=1)].astype(np.float64)
    seed = pts[np.argmin(pts[:, 0] ** 2 + pts[:, 1] ** 2)]  # on the optical axis
    near = pts[np.linalg.norm(pts - seed, axis=1) <= PATCH_HALF_M * np.sqrt(2)]
    centroid = near.mean(axis=0)
    ball = pts[np.linalg.norm(pts - centroid, axis=1) <= NORMAL_RADIUS_M]
    normal = _up(np.linalg.eigh(np.cov(ball.T))[1][:, 0], -centroid)
    q = _level(pts, normal, centroid)
    inside = (np.abs(q[:, 0]) <= PATCH_HALF_M) & (np.abs(q[:, 1]) <= PATCH_HALF_M)
    # "ICP" against the ground plane: the least-squares plane of the patch, once
    refit = _up(np.linalg.eigh(np.cov(q[inside].T))[1][:, 0], np.array([0.0, 0.0, 1.0]))
    q = _level(q, refit, q[inside].mean(axis=0))
    inside = (np.abs(q[:, 0]) <= PATCH_HALF_M) & (np.abs(q[:, 1]) <= PATCH_HALF_M)
    patch = q[inside]
    patch = patch - patch.mean(axis=0)
    pick = rng.permutation(len(patch))[:MAX_NORMALS]
    normals = pca_normals(q - q[inside].mean(axis=0), patch[pick], FEATURE_RADIUS_M)
    normals = normals[np.isfinite(normals).all(axis=1)]
    feats = np.concatenate([patch.std(axis=0), normals.std(axis=0)])
    return feats, pts[inside]


def vision_features(rgb: NDArray[np.uint8], patch_cam: F64) -> F64:
    """Eq. 3 features (24,) of the RGB pixels inside the box the depth patch projects to."""
    u = FOCAL_PX * patch_cam[:, 0] / patch_cam[:, 2] + (RGB_W - 1) / 2
    v = FOCAL_PX * patch_cam[:, 1] / patch_cam[:, 2] + (RGB_H - 1) / 2
    u0, u1 = (int(np.clip(np.round(w), 0, RGB_W)) for w in np.percentile(u, [1, 99]))
    v0, v1 = (int(np.clip(np.round(w), 0, RGB_H)) for w in np.percentile(v, [1, 99]))
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[v0:v1, u0:u1]), cv2.COLOR_RGB2HSV)
    h = hsv[..., 0].ravel().astype(np.float64)
    s = hsv[..., 1].ravel().astype(np.float64)
    hh = np.histogram(h, bins=10, range=(0, 180))[0] / h.size
    hs = np.histogram(s, bins=10, range=(0, 256))[0] / s.size
    return np.concatenate([[h.mean(), h.var(), s.mean(), s.var()], hh, hs])


def session_features(args: tuple[int, int, int, int]) -> tuple[F64, F64]:
    """(depth (S, 6), vision (S, 24)) of one session of one terrain."""
    tidx, session, n_spots, seed = args
    light = LIGHTS[session % 2]
    streams = vision_session(TERRAINS[tidx], session=session, n_spots=n_spots, light=light,
                             seed=seed, t0_ns=0)  # fmt: skip
    by = {s.topic: s for s in streams}
    rng = np.random.default_rng([seed, tidx, session, 99])
    depth, vision = [], []
    for cloud, rgb in zip(by["/kinect/points"].fields["points"],
                          by["/kinect/rgb"].fields["data"], strict=True):  # fmt: skip
        d, patch = depth_features(cloud, rng)
        depth.append(d)
        vision.append(vision_features(rgb, patch))
    return np.array(depth), np.array(vision)


def dataset(seed: int, n_sessions: int, n_spots: int, jobs: int) -> dict[str, F64]:
    """Features, labels and session groups of the whole preset."""
    work = [(t, k, n_spots, seed) for t in range(len(TERRAINS)) for k in range(n_sessions)]
    with ProcessPoolExecutor(jobs) as pool:
        out = list(pool.map(session_features, work))
    y = np.repeat([w[0] for w in work], n_spots)
    groups = np.repeat([w[1] for w in work], n_spots)
    return {"depth": np.concatenate([o[0] for o in out]),
            "vision": np.concatenate([o[1] for o in out]), "y": y, "groups": groups}  # fmt: skip


def _search(inner: Any) -> GridSearchCV:
    pipe = make_pipeline(StandardScaler(), SVC(kernel="rbf"))
    return GridSearchCV(pipe, GRID, cv=inner, n_jobs=1)


def grouped_cv(x: F64, y: F64, groups: F64) -> tuple[F64, list[dict[str, Any]]]:
    """Predictions of leave-one-session-out CV (inner grid search grouped too)."""
    pred = np.zeros_like(y)
    chosen = []
    for train, test in LeaveOneGroupOut().split(x, y, groups):
        search = _search(GroupKFold(n_splits=3))
        search.fit(x[train], y[train], groups=groups[train])
        pred[test] = search.predict(x[test])
        chosen.append(search.best_params_)
    return pred, chosen


def paper_split(x: F64, y: F64, seed: int) -> tuple[F64, F64, dict[str, Any]]:
    """(test labels, predictions, chosen params) of a random stratified 60/24 split."""
    xtr, xte, ytr, yte = train_test_split(x, y, test_size=24 / 84, stratify=y, random_state=seed)
    search = _search(StratifiedKFold(5, shuffle=True, random_state=seed)).fit(xtr, ytr)
    return yte, search.predict(xte), search.best_params_


def preset_split(x: F64, y: F64, groups: F64) -> tuple[F64, F64, dict[str, Any]]:
    """(test labels, predictions, chosen params): the last 2 sessions of every terrain are
    test, the grid search grouped by session on the others."""
    test = groups >= groups.max() - 1
    search = _search(GroupKFold(n_splits=min(3, len(np.unique(groups[~test])))))
    search.fit(x[~test], y[~test], groups=groups[~test])
    return y[test], search.predict(x[test]), search.best_params_


def report(name: str, y: F64, pred: F64) -> None:
    acc = float(np.mean(y == pred))
    prec, rec, _, _ = precision_recall_fscore_support(y, pred, average="macro", zero_division=0)
    print(f"  {name:36s} accuracy {acc:.3f}  macro precision {prec:.3f}  macro recall {rec:.3f}")


def confusion(y: F64, pred: F64) -> None:
    cm = confusion_matrix(y, pred, labels=range(len(TERRAINS)))
    print("      " + " ".join(f"{k + 1:>4d}" for k in range(len(TERRAINS))))
    for k, row in enumerate(cm):
        cells = " ".join(f"{c:4d}" for c in row)
        print(f"  {k + 1:2d} {cells}   {ABBREV[TERRAINS[k]]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sessions", type=int, default=4, help="sessions per terrain")
    ap.add_argument("--spots", type=int, default=21, help="spots per session")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--save", help="write the features to this .npz")
    ap.add_argument("--load", help="read the features from this .npz instead of generating")
    args = ap.parse_args()
    start = time.perf_counter()
    if args.load:
        data = dict(np.load(args.load))
    else:
        data = dataset(args.seed, args.sessions, args.spots, args.jobs)
        if args.save:
            np.savez(args.save, **data)
    took, n_sessions = time.perf_counter() - start, int(data["groups"].max()) + 1
    n_spots = len(data["y"]) // (n_sessions * len(TERRAINS))
    print(f"features of {len(data['y'])} spots in {took:.0f} s (seed {args.seed}, "
          f"{n_spots} spots × {n_sessions} sessions per terrain)")  # fmt: skip
    y, groups = data["y"], data["groups"]
    for name, target in (("depth", 0.48), ("vision", 0.66)):
        x = data[name]
        print(f"{name} (Table 1: {target:.2f})")
        pred, chosen = grouped_cv(x, y, groups)
        report("leave-one-session-out CV", y, pred)
        yte, pte, best = paper_split(x, y, args.seed)
        report("paper split 60/24 (random)", yte, pte)
        yps, pps, best_ps = preset_split(x, y, groups)
        report("preset split (last 2 sessions test)", yps, pps)
        print(f"  grid choices: per fold {chosen}; random split {best}; preset split {best_ps}")
        print("  confusion, leave-one-session-out (rows = true, paper numbering):")
        confusion(y, pred)
    print(f"total {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
