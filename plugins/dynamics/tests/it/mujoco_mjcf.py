"""Oracle for tests/it/mjcf.rs: MuJoCo on our exported MJCF.

Reads JSON {"mjcf": path, "states": [{"pos": [3], "quat": [4] (w x y z), "v": [3], "w": [3],
"a": [3], "dw": [3], "q": [15], "qd": [15], "qdd": [15]}, ...]} from stdin: the free joint's
position, orientation, linear velocity and acceleration of the pelvis origin (world) and angular
velocity and acceleration (pelvis axes), then q1..q15 and their rates. Writes {"mass", "com"
(whole body at qpos0), "nq", "nv", "tau": [[15] ...]} with mj_inverse's joint forces (contacts
disabled), joints matched by name ("q4_r_hip_sagittal" is q4).
"""
import json
import sys

import mujoco
import numpy as np

req = json.load(sys.stdin)
model = mujoco.MjModel.from_xml_path(req["mjcf"])
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
out = {
    "mass": float(model.body_subtreemass[0]),
    "com": data.subtree_com[0].tolist(),
    "nq": int(model.nq),
    "nv": int(model.nv),
    "tau": [],
}
hinges = {}
free = None
for j in range(model.njnt):
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
    if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
        free = (model.jnt_qposadr[j], model.jnt_dofadr[j])
    else:
        hinges[int(name.split("_")[0][1:]) - 1] = (model.jnt_qposadr[j], model.jnt_dofadr[j])
assert free is not None and sorted(hinges) == list(range(15)), sorted(hinges)
model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
for s in req["states"]:
    qp, dof = free
    data.qpos[qp : qp + 3] = s["pos"]
    data.qpos[qp + 3 : qp + 7] = s["quat"]
    data.qvel[dof : dof + 3] = s["v"]
    data.qvel[dof + 3 : dof + 6] = s["w"]
    data.qacc[dof : dof + 3] = s["a"]
    data.qacc[dof + 3 : dof + 6] = s["dw"]
    for k, (qa, da) in hinges.items():
        data.qpos[qa] = s["q"][k]
        data.qvel[da] = s["qd"][k]
        data.qacc[da] = s["qdd"][k]
    mujoco.mj_inverse(model, data)
    out["tau"].append([float(data.qfrc_inverse[hinges[k][1]]) for k in range(15)])
json.dump(out, sys.stdout)
