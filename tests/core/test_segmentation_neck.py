"""The neck paths reach the sides of the neck when the head's stretch ran out along the shoulders (segmentation.neck_sides)."""
import numpy as np

from humanmodel_addon.core.segmentation import neck_sides, resample_closed

#: A front outline from the top of the head toward the image's right: head, neck, level shoulders, arms, legs.
RIGHT = [(0, -100), (14, -92), (18, -70), (14, -50), (10, -40), (10, -20), (60, -14), (70, 0), (75, 80), (40, 200),
         (0, 200)]
OUTLINE = np.array(RIGHT + [(-x, y) for x, y in RIGHT[-2:0:-1]], np.float64)
JOINTS = {"ShoulderCenter": np.array([0.0, -10.0]), "Head": np.array([0.0, -70.0])}


def _paths(points, start_x):
    """A first path starting on the right shoulder at ``start_x`` and a last one ending at its mirror."""
    right = np.nonzero((points[:, 1] < 0) & (points[:, 1] > -30) & (points[:, 0] > 0))[0]
    left = np.nonzero((points[:, 1] < 0) & (points[:, 1] > -30) & (points[:, 0] < 0))[0]
    a = right[np.argmin(np.abs(points[right, 0] - start_x))]
    b = left[np.argmin(np.abs(points[left, 0] + start_x))]
    return [np.arange(a, a + 20), np.arange(a + 20, b - 20), np.arange(b - 20, b + 1)]


def test_a_stretch_out_on_the_shoulders_gives_the_neck_back_to_its_paths():
    points = resample_closed(OUTLINE, 3.0)
    five = _paths(points, 45.0)
    out = neck_sides(points, five, JOINTS, limit=33, half_width=20.0)
    for path, x in ((out[0], 10.0), (out[-1], -10.0)):
        np.testing.assert_array_equal(np.diff(path), 1)                  # still one run of the contour
    np.testing.assert_allclose(points[out[0][0]], [10.0, -20.0], atol=3.5)   # the side of the neck
    np.testing.assert_allclose(points[out[-1][-1]], [-10.0, -20.0], atol=3.5)
    np.testing.assert_array_equal(out[1], five[1])
    # paths that already start at the neck, or a neck out of reach, are left as they were
    at_neck = _paths(points, 10.0)
    assert all(np.array_equal(a, b) for a, b in zip(neck_sides(points, at_neck, JOINTS, limit=33, half_width=20.0),
                                                    at_neck))
    short = neck_sides(points, five, JOINTS, limit=3, half_width=20.0)
    assert all(np.array_equal(a, b) for a, b in zip(short, five))
