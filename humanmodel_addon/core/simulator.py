"""A Kinect v1 simulator: synthetic participants with exact ground truth (the stages' yardstick).

One call, :func:`simulate_participant`, makes one participant the way the
dissertation's ten were captured (§6.2): a person of their own body shape and
clothes stands in the template's A-pose ~2.3-2.8 m in front of a Kinect v1,
which saves the color image, the depth image, the body (player) pixels, the
skeleton, the face-tracking parameters and its color-depth calibration.

What is simulated, and how
--------------------------
Body
    The template (MakeHuman's base mesh) reshaped by MakeHuman's macro targets
    (:mod:`.simulation.shape`: gender, age, muscle, weight, height,
    proportions) and scaled uniformly about the feet to a sampled stature
    (1.55-1.75 m women, 1.65-1.95 m men).
Clothes
    Per-vertex regions from the skinning weights and positions along the
    bones: shirt (torso and upper arms; short or long sleeves), trousers or
    shorts, skin, hair (top and back of the head), shoes. Each region has its
    own colour with a mild procedural texture (noise, optional stripes)
    evaluated on the rest-pose surface, so it sticks to the body. Clothing
    vertices are pushed out along their normals by a few millimetres of
    low-frequency noise (cloth bulges) and, with ``fold_near_armpit``, by a
    small bump on the torso side below that armpit (Fig. 5.10's cloth fold).
Pose
    The template's A-pose (its rest pose) with per-participant changes of
    arm abduction/flexion, elbow bend and leg abduction of a few degrees,
    posed through the template's own skinning weights; a small body turn.
Camera
    :mod:`.simulation.kinect`: Burrus's Kinect v1 calibration, no lens
    distortion. Color 640x480, rendered ``supersample`` x ``supersample``
    times per pixel and box-filtered, so the true alpha is the exact covered
    fraction of each pixel; Lambert shading; a background photograph (or a
    procedural room) with a patch coloured like the person's clothes.
    Depth 640x480 from the depth camera's pinhole over the person, a wall
    and the floor, with noise ``sigma = depth_noise_mm_at_1m * (z / 1 m)^2``
    (1.4 mm at 1 m, ~9 mm at 2.5 m), dropout in a band along depth edges,
    and 1 mm quantisation. The body mask is the person's depth pixels made
    ragged (random 1-2 px erosion/dilation along the edge).
Misregistration
    The capture reports Burrus's calibration but the color image is rendered
    with a slightly different true color camera (:class:`Misregistration`),
    so the body mask mapped to color with the reported calibration lands 2-6
    px to the right, more on the right (Fig. 5.4, corrected by eq. 5.1).
Skeleton and face
    The 20 Kinect joints of the posed rig with 1-3 cm Gaussian noise; face
    position (head centroid), scale (head height over the template's) and
    rotation from the posed head.

Ground truth (:class:`Truth`, written to ``<capture folder>/truth/``)
---------------------------------------------------------------------
``alpha.npy``            (H, W) float32 true alpha of the color image
``contour.npy``          (K, 2) float64 (x, y) sub-pixel 0.5 iso-line of the true alpha, from the head
                         toward the image's right (the person's left side first), closed, first point not repeated
``vertices_camera.npy``  (V, 3) float64 posed mesh vertices, metres, true COLOR camera frame
``joints.npy``           (20, 3) float64 true joints, metres, depth camera frame (``skeleton.JOINT_NAMES``)
``surface_color.png``    (H, W, 3) RGB true unshaded colour of every covered color pixel (mean over the
                         pixel's covered samples), 0 where the alpha is 0
``corners.json``         armpits and crotch: contour index and (x, y)
``participant.json``     shape sliders, stature, clothes, pose, camera placement, true and reported

Where it lives
--------------
This module is the simulator's public face; the code is in the
:mod:`.simulation` package, one module per seam above: ``params`` (the
settings), ``population`` (seeds, strata, each participant's description),
``shape`` and ``body`` (Body), ``clothes`` (Clothes), ``pose`` (Pose),
``kinect`` (Camera, Misregistration), ``color`` and ``depth`` (the two
images), ``realism`` (the evaluation population's sensor and room),
``tracking`` (Skeleton and face), ``truth`` and ``folder`` (Ground truth), and
``participant``, which runs them in order.
"""
from .simulation.clothes import REGIONS, clothing_regions
from .simulation.color import BackgroundProvider, procedural_background
from .simulation.folder import TRUTH_FOLDER, load_participant, load_truth, write_participant
from .simulation.kinect import as_reported_camera, measure_misregistration, rendering_calibration, true_joints_as_reported
from .simulation.params import SimulatorParams, evaluation_params
from .simulation.participant import TargetSource, simulate_participant, simulate_population
from .simulation.population import Stratum, participant_seeds, population_strata
from .simulation.truth import Truth

__all__ = [
    "BackgroundProvider", "REGIONS", "SimulatorParams", "Stratum", "TRUTH_FOLDER", "TargetSource", "Truth",
    "as_reported_camera", "clothing_regions", "evaluation_params", "load_participant", "load_truth",
    "measure_misregistration", "participant_seeds", "population_strata", "procedural_background",
    "rendering_calibration", "simulate_participant", "simulate_population", "true_joints_as_reported",
    "write_participant",
]
