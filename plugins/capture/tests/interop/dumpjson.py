"""Shared output of the interop dump scripts: JSON lines with non-finite floats as null."""
import json
import math


def clean(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, list):
        return [clean(v) for v in o]
    if isinstance(o, dict):
        return {k: clean(v) for k, v in o.items()}
    return o


def print_dumps(dump, paths):
    """Prints `dump(path)` of each path as one JSON line."""
    for p in paths:
        print(json.dumps(clean(dump(p))), flush=True)
