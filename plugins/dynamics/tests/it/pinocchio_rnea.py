"""Oracle for tests/it/rnea.rs: Pinocchio's rnea and crba on our exported URDF.

Reads JSON {"urdf": path, "states": [{"q": [21], "v": [21], "a": [21]}, ...]} from stdin, in our
q1..q21 order, and writes {"tau": [[21]...], "mass": [[21*21]...]} (mass row-major) to stdout.
Joints are matched by name ("q4_r_hip_sagittal" is q4); continuous joints are (cos, sin) in
Pinocchio's configuration vector.
"""
import json
import sys

import numpy as np
import pinocchio as pin

req = json.load(sys.stdin)
model = pin.buildModelFromUrdf(req["urdf"])
model.gravity.linear = np.array([0.0, -9.81, 0.0])
data = model.createData()
assert model.nv == 21, model.nv

# Our index (0-based) -> (idx_q, nq, idx_v) in Pinocchio.
ours = {}
for j in range(1, model.njoints):
    name = model.names[j]
    k = int(name.split("_")[0][1:]) - 1
    jm = model.joints[j]
    ours[k] = (jm.idx_q, jm.nq, jm.idx_v)
assert sorted(ours) == list(range(21)), sorted(ours)
perm = [ours[k][2] for k in range(21)]

out = {"tau": [], "mass": []}
for s in req["states"]:
    q = np.zeros(model.nq)
    v = np.zeros(model.nv)
    a = np.zeros(model.nv)
    for k in range(21):
        iq, nq, iv = ours[k]
        if nq == 2:
            q[iq], q[iq + 1] = np.cos(s["q"][k]), np.sin(s["q"][k])
        else:
            q[iq] = s["q"][k]
        v[iv] = s["v"][k]
        a[iv] = s["a"][k]
    tau = pin.rnea(model, data, q, v, a)
    m = pin.crba(model, data, q)
    m = np.triu(m) + np.triu(m, 1).T
    out["tau"].append([float(tau[perm[k]]) for k in range(21)])
    out["mass"].append([float(m[perm[i], perm[k]]) for i in range(21) for k in range(21)])
json.dump(out, sys.stdout)
