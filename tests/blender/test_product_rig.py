"""The refit rig in Blender lands near the simulator's true joints (one participant: the committed sample).

The issue's figure (bone heads within 3 cm, mean over the benchmark
participants) is measured by ``scripts/benchmarks/rig.py``; this test only
guards against gross regressions on one participant with a looser bound of
6 cm mean (``make demo`` reports 4.2 cm for the sample: its simulated Kinect
skeleton is noisier than most of the benchmark's, and the arms' angles differ
a little from the rest pose).
"""
import os
import pathlib

import bpy
import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[2]
os.environ.setdefault("HUMANMODEL_CACHE_DIR", str(REPO / ".cache" / "encodings"))

from humanmodel_addon.blender import armature_io, model_io, runtime, template_io  # noqa: E402
from humanmodel_addon.core import truth_measures as metrics  # noqa: E402
from humanmodel_addon.core.capture_formats import SAMPLE_CAPTURE  # noqa: E402

LOOSE_MEAN_M = 0.06


def test_refit_rig_near_true_joints(template_objects):
    scene = bpy.context.scene
    assert bpy.ops.humanmodel.load_sample() == {"FINISHED"}
    assert bpy.ops.humanmodel.build() == {"FINISHED"}
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    st = runtime.state(scene)
    (body,) = template_io.find_tagged(scene.objects, template_io.ROLE_BODY)
    (rig,) = template_io.find_tagged(scene.objects, template_io.ROLE_RIG)
    bones = armature_io.read_bones(body, rig)  # what Blender now holds, body space
    template = st.scene_template.template
    assert list(bones["names"]) == list(st.scene_template.user.rig_bone_names)
    sized = model_io.sized_result(body, rig, st.scene_template, st.result)   # written at the participant's size
    joints = template.joint_positions(bones["heads"], bones["tails"])
    placed = st.result.reshape.placement.apply((joints - [0.0, 0.0, sized.lift]) / sized.scale)
    truth = metrics.load_truth_if_any(SAMPLE_CAPTURE)
    err = np.linalg.norm(placed - metrics.truth_joints_camera(truth, st.capture), axis=1)
    assert err.mean() < LOOSE_MEAN_M, f"mean joint error {err.mean():.3f} m"
    # the Blender rig is exactly the core's rule evaluation (float32 storage aside)
    assert np.abs(bones["heads"] - sized.bone_heads).max() < 1e-5
