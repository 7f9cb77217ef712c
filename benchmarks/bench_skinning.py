"""Linear-blend skinning of the template (13380 vertices x 4 influences) and template import time.

Targets: skinning one pose <= 2 ms in-process.  Run: python benchmarks/bench_skinning.py
"""

import sys

import numpy as np

from _common import SAMPLE, best_of, report
from usdbody.makehuman import MakeHumanSource, build_template
from usdbody.skinning import forward_kinematics, linear_blend_skinning, skinning_transforms
from usdbody.usdio import skel as skel_io

t = skel_io.read_template(SAMPLE / "template.usda")
rng = np.random.default_rng(0)
pose = t.rig.rest_transforms.copy()
pose[:, 3, :3] += rng.normal(scale=0.01, size=(t.n_joints, 3))
xf = skinning_transforms(forward_kinematics(pose, t.rig.parents), t.rig.bind_transforms)
print(f"template: {t.n_vertices} vertices, {t.n_joints} joints, {t.joint_indices.shape[1]} influences")
report("skin one pose (matrices given)", best_of(lambda: linear_blend_skinning(
    t.points, t.joint_indices, t.joint_weights, xf), repeat=20, number=10), 0.002)
report("FK + skin one pose", best_of(lambda: linear_blend_skinning(
    t.points, t.joint_indices, t.joint_weights,
    skinning_transforms(forward_kinematics(pose, t.rig.parents), t.rig.bind_transforms)), repeat=20, number=10))
src = MakeHumanSource(SAMPLE / "makehuman")
report("build_template (no regressor, warm source)", best_of(lambda: build_template(src), repeat=3))
report("build_template (cold source)", best_of(lambda: build_template(MakeHumanSource(SAMPLE / "makehuman")), repeat=3))
sys.exit(0)
