"""The pure core must work without Blender: block Blender modules for these tests."""
import importlib.abc
import sys

import pytest

import numpy as np

from humanmodel_addon.core import pipeline
from humanmodel_addon.core.anchors import silhouette_contour
from humanmodel_addon.core.capture import TRACKED, Calibration, Capture, Intrinsics, Joints
from humanmodel_addon.core.contour import contour_normals, refine_subpixel
from humanmodel_addon.core.evaluation import model_coverage
from humanmodel_addon.core.raster import quads_to_triangles
from humanmodel_addon.core.pose import template_pose_ranges
from humanmodel_addon.core.skeleton import JOINT_NAMES
from humanmodel_addon.core.template import load_template

BLENDER_MODULES = ("bpy", "bmesh", "mathutils", "gpu", "bpy_extras")


class _BlockBlender(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLENDER_MODULES:
            raise ImportError(f"{name} is blocked in core tests: the core must not import Blender")
        return None


@pytest.fixture(autouse=True, scope="session")
def _no_blender():
    saved = {k: sys.modules.pop(k) for k in list(sys.modules) if k.split(".")[0] in BLENDER_MODULES}
    finder = _BlockBlender()
    sys.meta_path.insert(0, finder)
    yield
    sys.meta_path.remove(finder)
    sys.modules.update(saved)


@pytest.fixture(scope="module")
def template():
    """The shipped template, loaded afresh for each test module."""
    return load_template()


@pytest.fixture(scope="module")
def ranges(template):
    """The template's initial-pose ranges (``pose.template_pose_ranges``)."""
    return template_pose_ranges(template)


@pytest.fixture(scope="session")
def prepared():
    """The shipped template with its anchors and encoding (cached under .cache/encodings)."""
    return pipeline.prepare_template(cache_dir=pipeline.SHIPPED_TEMPLATE.parents[1] / ".cache" / "encodings")


@pytest.fixture(scope="session")
def template_capture(prepared):
    """A capture of the template itself, seen by the anchors' front camera (depth and color frames equal)."""
    t, cam = prepared.template, prepared.anchors.camera
    k = cam.matrix
    intr = Intrinsics(fx=k[0, 0], fy=k[1, 1], cx=k[0, 2], cy=k[1, 2], width=cam.width, height=cam.height)
    cal = Calibration(color=intr, depth=intr, rotation=np.eye(3), translation=np.zeros(3))
    joints = Joints(positions=cam.to_camera(t.joint_positions()), states=np.full(len(JOINT_NAMES), TRACKED, np.int8))
    color = np.zeros((cam.height, cam.width, 3), np.uint8)
    depth = np.full((cam.height, cam.width), 2500, np.uint16)
    capture = Capture(color=color, depth=depth, body_index=np.zeros((cam.height, cam.width), bool),
                      joints=joints, calibration=cal, device="test")
    jxy, _ = cam.project(t.joint_positions())
    contour = silhouette_contour(t, t.vertices, cam, {n: jxy[i] for i, n in enumerate(JOINT_NAMES)})
    # the traced pixel boundary lies about a pixel inside the silhouette; move it onto
    # the coverage's 0.5 iso-line, as the silhouette stage does with the alpha matte
    coverage = model_coverage(cam.to_camera(t.vertices), quads_to_triangles(t.face_vertex_counts, t.face_vertices),
                              intr).astype(np.float32)
    contour = refine_subpixel(contour, contour_normals(contour), coverage, level=0.5)
    return capture, contour
