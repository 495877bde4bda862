"""Benchmark section: the person found in depth alone among clutter (issue 19, ``core/person_mask.py``).

Scenes: each benchmark participant (``population.participants``) with synthetic
clutter drawn into its depth image by z-buffer, in metric sizes through the
depth intrinsics:

- a **pole** running from the top to the bottom of the image, beside the
  person, nearer the sensor or level with them;
- a **door frame** (two posts and a lintel, touching the top edge) behind the person;
- a **side wall** receding from one image edge;
- **furniture**: a solid box (a cabinet, a table) standing on the floor beside or behind the person;
- a **second person** (another participant's mask and depth, scaled to a
  distance 0.5-1.2 m further back, feet on the floor).

The true mask is the participant's own body mask minus what clutter in front
of them hides. Rows: IoU of :func:`estimate_body_mask` (depth alone, no
skeleton) per scene, the minimum and mean (``iou_min`` is the issue's goal,
>= 0.9), the same with the capture's skeleton, and the scenes with the
person removed (clutter only), each of which must be refused.

Tuning data and evaluation data are kept apart: the clutter here is drawn
with ``CLUTTER_SEED`` on the evaluation population; the detector's
parameters were tuned on ``scripts/simulate.py --seed 7`` participants with
clutter seed 77 (``tuning_scenes``).
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from benchmarks.common import Section, md_table
from benchmarks.population import participants

GOAL_IOU_MIN = 0.9
CLUTTER_SEED = 19
#: Clutter kinds per scene, cycled over the participants (every scene has a pole or a frame and a second person).
SCENE_KINDS = (
    ("pole", "second_person"),
    ("door_frame", "furniture"),
    ("pole", "side_wall", "furniture"),
    ("second_person", "door_frame"),
    ("pole", "furniture", "second_person"),
    ("side_wall", "second_person"),
    ("pole", "pole", "furniture"),
    ("door_frame", "second_person", "furniture"),
    ("side_wall", "pole", "second_person"),
    ("pole", "door_frame", "furniture", "second_person"),
)


def _floor_row(depth_mm: np.ndarray, column: int, z_m: float) -> int:
    """The lowest image row at ``column`` where the floor is at least ``z_m`` away (the floor recedes upward)."""
    col = depth_mm[:, column].astype(np.float64) / 1000.0
    h = len(col)
    for row in range(h - 1, h // 2, -1):
        if col[row] >= z_m:
            return row
    return h - 1


class _Scene:
    """A depth image with a z-buffer, drawn in metric sizes through pinhole intrinsics."""

    def __init__(self, capture, truth_mask: np.ndarray):
        self.k = capture.calibration.depth
        self.depth = capture.depth.astype(np.float64) / 1000.0
        self.person = truth_mask.copy()
        self.h, self.w = self.depth.shape
        self.original = capture.depth.copy()

    def px(self, metres: float, z: float) -> float:
        return metres * self.k.fx / z

    def draw(self, region: np.ndarray, z) -> None:
        """Put a surface at depth ``z`` (scalar or per-pixel) over ``region`` where it is nearer."""
        zz = np.broadcast_to(np.asarray(z, np.float64), self.depth.shape)
        cur = np.where(self.depth > 0, self.depth, np.inf)
        nearer = region & (zz < cur)
        self.depth[nearer] = zz[nearer]
        self.person &= ~nearer

    def person_box(self):
        ys, xs = np.nonzero(self.person)
        return xs.min(), xs.max(), ys.min(), ys.max()

    def free_column(self, rng, width_px: float, *, avoid=None) -> int:
        """A column for something ``width_px`` wide, clear of the person (and ``avoid``) by a margin."""
        x0, x1, _, _ = self.person_box()
        margin = 12 + width_px / 2
        options = [c for c in range(int(margin), int(self.w - margin))
                   if c < x0 - margin or c > x1 + margin]
        if avoid is not None:
            options = [c for c in options if abs(c - avoid) > 2 * margin] or options
        if not options:
            return int(rng.choice([int(margin), int(self.w - margin)]))
        return int(rng.choice(options))

    def inside_column(self, rng, width_px: float) -> int:
        """A column for something ``width_px`` wide, fully inside the image (it may pass behind the person)."""
        margin = 12 + width_px / 2
        if margin >= self.w - margin:
            return self.w // 2
        return int(rng.uniform(margin, self.w - margin))

    def capture(self, capture):
        depth = np.where(np.isfinite(self.depth), np.rint(self.depth * 1000.0), 0)
        return dataclasses.replace(capture, depth=np.clip(depth, 0, 65535).astype(np.uint16), body_index=None)


def _person_depth(capture, mask) -> float:
    return float(np.median(capture.depth[mask & (capture.depth > 0)])) / 1000.0


def _add(scene: _Scene, kind: str, rng, z_person: float, other=None) -> None:
    h, w = scene.h, scene.w
    cols = np.arange(w)[None, :]
    rows = np.arange(h)[:, None]
    if kind == "pole":
        z = z_person + rng.uniform(-0.8, 0.1)
        width = scene.px(rng.uniform(0.04, 0.1), z)
        c = scene.free_column(rng, width)
        scene.draw((np.abs(cols - c) <= width / 2) & (rows >= 0), z)
    elif kind == "door_frame":
        z = z_person + rng.uniform(0.4, 0.9)
        x0, x1, _, _ = scene.person_box()
        opening = scene.px(rng.uniform(0.9, 1.2), z)
        mid = 0.5 * (x0 + x1) + rng.uniform(-20, 20)
        post = scene.px(0.08, z)
        left, right = mid - opening / 2, mid + opening / 2
        lintel = scene.px(rng.uniform(0.08, 0.15), z)
        frame = ((np.abs(cols - left) <= post / 2) | (np.abs(cols - right) <= post / 2)) & (rows >= 0)
        frame |= (rows <= lintel) & (cols >= left) & (cols <= right)
        scene.draw(frame, z)
    elif kind == "side_wall":
        x0, x1, _, _ = scene.person_box()
        on_left = x0 > w - x1
        span = (x0 - 15) if on_left else (w - x1 - 15)
        extent = max(10, int(span * rng.uniform(0.4, 0.9)))
        z_near, z_far = z_person - rng.uniform(0.0, 0.5), z_person + rng.uniform(1.0, 2.0)
        t = (cols / extent) if on_left else ((w - 1 - cols) / extent)
        region = (t <= 1.0) & (rows >= 0)
        scene.draw(region, np.broadcast_to(z_near + (z_far - z_near) * np.clip(t, 0, 1), (h, w)))
    elif kind == "furniture":
        z = z_person + rng.uniform(-0.3, 1.0)
        width = scene.px(rng.uniform(0.4, 1.0), z)
        height = scene.px(rng.uniform(0.5, 1.2), z)
        c = scene.free_column(rng, width)
        bottom = _floor_row(scene.original, c, z)
        box = (np.abs(cols - c) <= width / 2) & (rows <= bottom) & (rows >= bottom - height)
        scene.draw(box, z)
    elif kind == "second_person":
        cap2, mask2 = other
        z2_orig = _person_depth(cap2, mask2)
        z2 = z_person + rng.uniform(0.5, 1.2)
        s = z2_orig / z2
        ys, xs = np.nonzero(mask2)
        foot_y, cx2 = ys.max(), 0.5 * (xs.min() + xs.max())
        width = (xs.max() - xs.min()) * s
        c = scene.inside_column(rng, width)
        bottom = _floor_row(scene.original, c, z2)
        # inverse map: scene pixel -> the other participant's pixel
        src_x = np.rint((cols - c) / s + cx2).astype(int)
        src_y = np.rint((rows - bottom) / s + foot_y).astype(int)
        ok = (src_x >= 0) & (src_x < w) & (src_y >= 0) & (src_y < h)
        sx, sy = np.where(ok, src_x, 0), np.where(ok, src_y, 0)
        body = ok & mask2[sy, sx]
        z_img = cap2.depth[sy, sx].astype(np.float64) / 1000.0 - z2_orig + z2
        scene.draw(body & (cap2.depth[sy, sx] > 0), z_img)
    else:
        raise ValueError(kind)


def cluttered_scene(capture, mask, kinds, rng, other=None):
    """``(capture without body mask, true mask)`` of one participant with the named clutter."""
    scene = _Scene(capture, mask)
    z = _person_depth(capture, mask)
    for kind in kinds:
        _add(scene, kind, rng, z, other)
    return scene.capture(capture), scene.person


def empty_scene(capture, mask, kinds, rng, other=None):
    """The same clutter with the participant replaced by the wall/floor behind (the room without them)."""
    h, w = mask.shape
    depth = capture.depth.astype(np.float64)
    # fill the person's pixels from the nearest non-person pixels in their rows, further back
    filled = depth.copy()
    grown = np.zeros_like(mask)
    import cv2

    grown = cv2.dilate(mask.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    for y in np.nonzero(grown.any(axis=1))[0]:
        xs = np.nonzero(~grown[y] & (depth[y] > 0))[0]  # the wall and floor, not the sensor's holes (0)
        if len(xs):
            holes = np.nonzero(grown[y])[0]
            filled[y, holes] = np.interp(holes, xs, depth[y, xs])
    room = dataclasses.replace(capture, depth=np.rint(filled).astype(np.uint16))
    empty_truth = np.zeros_like(mask)
    scene = _Scene(room, empty_truth)
    z = _person_depth(capture, mask)
    # clutter placed as if the person were there (so it stays out of where they stood)
    scene.person = mask.copy()
    for kind in (k for k in kinds if k != "second_person"):  # a second person would be a person
        _add(scene, kind, rng, z, other)
    return scene.capture(room)


def _iou(a, b) -> float:
    union = (a | b).sum()
    return float((a & b).sum() / union) if union else 0.0


def evaluate(people, *, seed: int) -> dict:
    """Measure the depth-only person mask on the cluttered scenes built from ``people`` [(capture, mask)]."""
    from humanmodel_addon.core.errors import HumanModelError
    from humanmodel_addon.core.person_mask import estimate_body_mask

    rows, ious, ious_sk, refused, seconds = [], [], [], [], []
    for i, (capture, mask) in enumerate(people):
        kinds = SCENE_KINDS[i % len(SCENE_KINDS)]
        other = people[(i + 1) % len(people)]
        rng = np.random.default_rng([seed, i])
        scene, truth = cluttered_scene(capture, mask, kinds, rng, other)
        row = {"scene": i + 1, "clutter": "+".join(kinds)}
        for label, cap, out in (("iou", dataclasses.replace(scene, joints=None), ious), ("iou_skeleton", scene,
                                                                                       ious_sk)):
            t0 = time.perf_counter()
            try:
                got = estimate_body_mask(cap)
            except HumanModelError as err:
                row[label] = 0.0
                row[f"{label}_error"] = str(err)
                out.append(0.0)
                continue
            finally:
                if label == "iou":
                    seconds.append(time.perf_counter() - t0)
            row[label] = _iou(got, truth)
            out.append(row[label])
        room = empty_scene(capture, mask, kinds, np.random.default_rng([seed, i]), other)
        try:
            estimate_body_mask(dataclasses.replace(room, joints=None))
            row["empty_room"] = "found a person (wrong)"
            refused.append(False)
        except HumanModelError as err:
            row["empty_room"] = str(err)
            refused.append(True)
        rows.append(row)
    return {"scenes": len(rows), "iou_min": float(min(ious)), "iou_mean": float(np.mean(ious)),
            "iou_skeleton_min": float(min(ious_sk)), "iou_skeleton_mean": float(np.mean(ious_sk)),
            "empty_rooms_refused": int(sum(refused)), "empty_rooms": len(refused),
            "seconds_median": float(np.median(seconds)), "per_scene": rows}


def tuning_scenes(folder) -> list:
    """The tuning participants (``scripts/simulate.py --count 4 --seed 7 --out folder``) as [(capture, mask)]."""
    import pathlib

    from humanmodel_addon.core.capture import load_capture

    return [(c, c.body_index) for c in (load_capture(p) for p in sorted(pathlib.Path(folder).glob("participant_*")))]


def run(ctx) -> Section:
    people = [(capture, capture.body_index) for capture, _ in participants(ctx)]
    rows = evaluate(people, seed=CLUTTER_SEED)
    rows["goal_iou_min"] = GOAL_IOU_MIN
    rows["population"] = "the benchmark population (population.participants) with clutter seed 19"
    table = [[r["scene"], r["clutter"], r["iou"], r["iou_skeleton"],
              "refused" if not r["empty_room"].startswith("found") else "FOUND"] for r in rows["per_scene"]]
    md = (f"Depth-only person mask on {rows['scenes']} cluttered scenes: IoU min {rows['iou_min']:.3f} "
          f"(goal >= {GOAL_IOU_MIN}), mean {rows['iou_mean']:.3f}; with the skeleton min "
          f"{rows['iou_skeleton_min']:.3f}; empty rooms refused {rows['empty_rooms_refused']} of "
          f"{rows['empty_rooms']}; median {1000 * rows['seconds_median']:.0f} ms per scene.\n\n"
          + md_table(["scene", "clutter", "IoU (depth alone)", "IoU (with skeleton)", "empty room"], table))
    return Section(name="person_mask", rows=rows, markdown=md)


if __name__ == "__main__":  # tuning: python scripts/benchmarks/person_mask.py FOLDER_OF_TUNING_PARTICIPANTS
    import json
    import sys

    sys.path[:0] = [str(__import__("pathlib").Path(__file__).resolve().parents[2])]
    result = evaluate(tuning_scenes(sys.argv[1]), seed=77)
    print(json.dumps({k: v for k, v in result.items() if k != "per_scene"}, indent=1))
    for r in result["per_scene"]:
        print(r)
