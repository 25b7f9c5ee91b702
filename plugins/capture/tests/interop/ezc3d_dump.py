#!/usr/bin/env python3
"""Dump what ezc3d reads from C3D files, as one JSON object per line (one per file).

Used by plugins/capture/tests/it/files.rs to check that bip_capture reads the sample files the
way ezc3d does. Per file: labels, rate, frame count, units, missing count per label, the full
positions of a few sampled frames, per-label sums of valid coordinates, scaled analog samples
and events. Needs `pip install ezc3d`.
Usage: ezc3d_dump.py FILE.c3d...
"""
import sys

import ezc3d
import numpy as np
from dumpjson import print_dumps


def param(c, group, name):
    try:
        return c["parameters"][group][name]["value"]
    except KeyError:
        return None


def dump(path):
    try:
        c = ezc3d.c3d(path)
    except Exception as e:  # ezc3d raises plain RuntimeError/ValueError
        return {"path": path, "ok": False, "error": str(e)}
    pts = c["data"]["points"]  # (4, n_points, n_frames), NaN where invalid
    n_points, n_frames = pts.shape[1], pts.shape[2]
    labels = list(param(c, "POINT", "LABELS") or [])
    for extra in ("LABELS2", "LABELS3", "LABELS4"):
        labels += list(param(c, "POINT", extra) or [])
    labels = [l.strip() for l in labels[:n_points]]
    valid = ~np.isnan(pts[0]) & ~np.isnan(pts[1]) & ~np.isnan(pts[2])
    sample = sorted(set([0, n_frames // 3, n_frames // 2, n_frames - 1])) if n_frames else []
    frames = []
    for f in sample:
        frames.append([[float(v) for v in pts[:3, p, f]] if valid[p, f] else None for p in range(n_points)])
    sums = [float(np.where(valid[p], pts[0, p] + pts[1, p] + pts[2, p], 0.0).sum()) for p in range(n_points)]
    an = c["data"]["analogs"]  # (1, n_channels, n_samples), scaled
    a_sample = []
    if an.shape[2]:
        for s in sorted(set([0, an.shape[2] // 2, an.shape[2] - 1])):
            a_sample.append({"index": int(s), "values": [float(v) for v in an[0, :, s]]})
    units = param(c, "POINT", "UNITS")
    rate = param(c, "POINT", "RATE")
    ev = {}
    if "EVENT" in c["parameters"]:
        times = param(c, "EVENT", "TIMES")
        ev = {
            "labels": [l.strip() for l in (param(c, "EVENT", "LABELS") or [])],
            "contexts": [l.strip() for l in (param(c, "EVENT", "CONTEXTS") or [])],
            "times": np.asarray(times).T.tolist() if times is not None else [],
        }
    return {
        "path": path,
        "ok": True,
        "labels": labels,
        "n_points": int(n_points),
        "n_frames": int(n_frames),
        "first_frame": int(c["header"]["points"]["first_frame"]),
        "rate": float(rate[0]) if rate is not None and len(rate) else float(c["header"]["points"]["frame_rate"]),
        "units": units[0].strip() if units else None,
        "missing": [int(n_frames - valid[p].sum()) for p in range(n_points)],
        "sample_frames": sample,
        "frames": frames,
        "sums": sums,
        "analog_channels": int(an.shape[1]),
        "analog_samples": int(an.shape[2]),
        "analog_sample": a_sample,
        "header_events": {
            "times": [float(t) for t in c["header"]["events"]["events_time"]],
            "labels": [str(l) for l in c["header"]["events"]["events_label"]],
        },
        "events": ev,
    }


print_dumps(dump, sys.argv[1:])
