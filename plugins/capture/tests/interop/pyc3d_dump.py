#!/usr/bin/env python3
"""Dump what the pure-Python `c3d` package reads from C3D files, one JSON object per line, in
the same layout as ezc3d_dump.py (without events). Needs `pip install c3d`.
Usage: pyc3d_dump.py FILE.c3d...
"""
import sys
import warnings

import c3d
import numpy as np
from dumpjson import print_dumps


def dump(path):
    try:
        with open(path, "rb") as h:
            r = c3d.Reader(h)
            labels = [l.strip() for l in r.point_labels]
            rate = float(r.point_rate)
            pts, ana = [], []
            for _, points, analog in r.read_frames():
                pts.append(np.array(points, dtype=float))
                ana.append(np.array(analog, dtype=float))
    except Exception as e:
        return {"path": path, "ok": False, "error": str(e)}
    n_frames = len(pts)
    P = np.stack(pts) if n_frames else np.zeros((0, len(labels), 5))
    n_points = P.shape[1]
    labels = labels[:n_points]
    valid = (P[:, :, 3] >= 0) & np.isfinite(P[:, :, :3]).all(axis=2)
    sample = sorted(set([0, n_frames // 3, n_frames // 2, n_frames - 1])) if n_frames else []
    frames = [[[float(v) for v in P[f, p, :3]] if valid[f, p] else None for p in range(n_points)] for f in sample]
    sums = [float(np.where(valid[:, p], P[:, p, :3].sum(axis=1), 0.0).sum()) for p in range(n_points)]
    A = np.concatenate(ana, axis=1) if n_frames and ana[0].size else np.zeros((0, 0))
    a_sample = []
    if A.size:
        for s in sorted(set([0, A.shape[1] // 2, A.shape[1] - 1])):
            a_sample.append({"index": int(s), "values": [float(v) for v in A[:, s]]})
    return {
        "path": path,
        "ok": True,
        "labels": labels,
        "n_points": n_points,
        "n_frames": n_frames,
        "rate": rate,
        "missing": [int(n_frames - valid[:, p].sum()) for p in range(n_points)],
        "sample_frames": sample,
        "frames": frames,
        "sums": sums,
        "analog_channels": int(A.shape[0]),
        "analog_samples": int(A.shape[1]) if A.size else 0,
        "analog_sample": a_sample,
        "events": {},
    }


warnings.simplefilter("ignore")
print_dumps(dump, sys.argv[1:])
