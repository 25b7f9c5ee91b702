#!/usr/bin/env python3
"""Dump ezc3d's force-platform extraction (`ezc3d.c3d(path, extract_forceplat_data=True)`) of C3D
files, one JSON object per line (one per file).

Used by plugins/capture/tests/it/plates.rs to check bip_capture's force plates against ezc3d.
Per plate: its type, ezc3d's units, and force, moment (about the surface centre), centre of
pressure and free moment Tz (all in lab axes, ezc3d's units and sign) at up to 400 analog samples
spread over the trial plus the sample of the largest vertical force.

Usage: ezc3d_plates.py FILE.c3d...
"""
import sys

import ezc3d
import numpy as np
from dumpjson import print_dumps

N_SAMPLES = 400


def dump(path):
    try:
        c = ezc3d.c3d(path, extract_forceplat_data=True)
    except Exception as e:  # ezc3d raises plain RuntimeError/ValueError
        return {"path": path, "ok": False, "error": str(e)}
    types = list(c["parameters"].get("FORCE_PLATFORM", {}).get("TYPE", {}).get("value", []))
    plates = []
    for k, p in enumerate(c["data"]["platform"]):
        f = p["force"]
        n = f.shape[1]
        idx = sorted(set(np.linspace(0, n - 1, min(n, N_SAMPLES)).astype(int).tolist()
                         + ([int(np.nanargmax(np.abs(f[2])))] if n else [])))
        pick = lambda a: np.asarray(a)[:, idx].T.tolist()
        plates.append({
            "type": int(types[k]) if k < len(types) else None,
            "unit_force": p["unit_force"],
            "unit_moment": p["unit_moment"],
            "unit_position": p["unit_position"],
            "n_samples": int(n),
            "samples": idx,
            "force": pick(f),
            "moment": pick(p["moment"]),
            "cop": pick(p["center_of_pressure"]),
            "tz": pick(p["Tz"]),
        })
    return {"path": path, "ok": True, "plates": plates}


print_dumps(dump, sys.argv[1:])
