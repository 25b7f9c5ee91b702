"""MuJoCo beside our rapier simulation (docs/performance.md, "Dynamics: simulation"): the step
time of MuJoCo on the MJCF that `bipmirror model export-mjcf` writes, on the squat of the
`simulation step, squat` benchmark (benches/dynamics.rs): ankles, knees and hips 0 -> 0.5 rad
-> 0 over 2 s, the soles flat on the ground, joints held by a PD (3000 N m/rad, 60 N m s/rad)
applied as generalized forces, 1 ms steps, MuJoCo's default solver.

    bipmirror model export-mjcf -o bip.xml
    python3 plugins/dynamics/benches/mujoco_step.py bip.xml [seconds]

Prints the median and 99th percentile of mj_step alone (the PD, computed in Python, is not
timed) and the simulated pelvis height range.
"""
import sys
import time

import mujoco
import numpy as np

model = mujoco.MjModel.from_xml_path(sys.argv[1])
seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 10.0
data = mujoco.MjData(model)
hinge = {}
for j in range(model.njnt):
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
    if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
        hinge[int(name.split("_")[0][1:])] = (model.jnt_qposadr[j], model.jnt_dofadr[j])
kp, kd = 3000.0, 60.0
steps = int(seconds / model.opt.timestep)
times = np.empty(steps)
heights = np.empty(steps)
for k in range(steps):
    t = k * model.opt.timestep
    a = 0.25 * (1.0 - np.cos(2.0 * np.pi * t / 2.0))
    target = {q: 0.0 for q in hinge}
    for ankle, knee, hip in [(2, 3, 4), (6, 7, 8)]:
        target[ankle], target[knee], target[hip] = -a, 2.0 * a, -a
    data.qfrc_applied[:] = 0.0
    for q, (qa, da) in hinge.items():
        data.qfrc_applied[da] = kp * (target[q] - data.qpos[qa]) - kd * data.qvel[da]
    start = time.perf_counter()
    mujoco.mj_step(model, data)
    times[k] = time.perf_counter() - start
    heights[k] = data.qpos[1]
print(
    f"MuJoCo {mujoco.__version__}: {steps} steps of {model.opt.timestep} s, mj_step median "
    f"{np.median(times) * 1e6:.1f} us, p99 {np.percentile(times, 99) * 1e6:.1f} us; pelvis "
    f"height {heights.min():.3f} .. {heights.max():.3f} m"
)
