"""The template's anchors: edge anchors in eight ordered sets, and end anchors (dissertation §5.2.1).

Edge anchors are the vertices on the template's silhouette seen by a camera
facing it: the template is rendered white on black, and a vertex whose
projection lies within 1 px of the outer contour is a candidate; false
candidates behind a closer one are removed (Fig. 5.2). The template's own
silhouette is segmented exactly like a participant's contour (same code, the
template's joints projected), and each anchor joins the path of its nearest
contour point, ordered along the contour. End anchors are the vertices of the
head, hands and feet, found through the rig's skinning weights; they are kept
rigid and are never edge anchors.

Precomputed once per template and cached in an ``.npz`` beside it, keyed by a
hash of the mesh and the parameters.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib

import numpy as np
from scipy.spatial import cKDTree

from . import user_files
from .camera import PinholeCamera, front_camera
from .contour import outer_contour, order_contour
from .errors import HumanModelError
from .npz import load_npz, save_npz
from .raster import quads_to_triangles, rasterize
from .body_parts import END_PARTS
from .segmentation import PATH_NAMES, SegmentationParams, pixel_scale, segment_contour
from .skeleton import JOINT_NAMES
from .template import Template, mesh_hash


ANCHORS_FORMAT = 1


@dataclasses.dataclass(frozen=True)
class AnchorParams:
    """How edge anchors are found.

    Attributes
    ----------
    distance_m, focal_px, width, height : the virtual front camera (a Kinect v1
        color camera at the segmentation's reference distance, so the template
        is seen as the dissertation's participants were).
    contour_tolerance_px : float
        A vertex is a candidate when its projection is this close to the
        outer contour (1 px, §5.2.1).
    end_part_threshold : float
        Skinning weight above which a vertex belongs to an end part.
    spacing_intervals : int
        Keep at most one anchor per this many resampled contour points (the
        one nearest the contour). The 13k-vertex template has more silhouette
        vertices than a 3-px contour has points, and every anchor needs a
        contour point of its own (§5.3.1.1). With 1, anchors are spaced like
        contour points, as eq. 3.8's continuity (σ_C = 0.05 on the spacing
        ratio) expects: a one-anchor step per contour step has d_C ≈ 1.
    segmentation : SegmentationParams
        Used on the template's silhouette as on a participant's contour.
    """

    distance_m: float = 2.5
    focal_px: float = 525.0
    width: int = 640
    height: int = 480
    contour_tolerance_px: float = 1.0
    end_part_threshold: float = 0.5
    spacing_intervals: int = 1
    segmentation: SegmentationParams = SegmentationParams()

    def key(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True, default=str)


@dataclasses.dataclass(frozen=True)
class Anchors:
    """Edge anchors in eight ordered sets and the end anchors of one template.

    Attributes
    ----------
    edge_sets : tuple of 8 (n_k,) int64 arrays
        Vertex indices of each set, in contour order (``segmentation.PATH_NAMES``).
    end_sets : dict of str to (m,) int64 arrays
        Vertex indices of the head, hands and feet.
    edge_contour_index : tuple of 8 (n_k,) int64 arrays
        For each edge anchor, the index of its nearest point of the
        template's resampled contour (for display and ordering).
    contour : (M, 2) float64
        The template's resampled silhouette contour in the front camera.
    corners : dict of str to (2,) float64
        The template's armpits and crotch in the front camera.
    camera : PinholeCamera
        The front camera used.
    mesh_hash : str
    """

    edge_sets: tuple
    end_sets: dict
    edge_contour_index: tuple
    contour: np.ndarray
    corners: dict
    camera: PinholeCamera
    mesh_hash: str

    @property
    def edge_indices(self) -> np.ndarray:
        """All edge anchors, in set order."""
        return np.concatenate(self.edge_sets)

    @property
    def end_indices(self) -> np.ndarray:
        """All end anchors."""
        return np.unique(np.concatenate(list(self.end_sets.values())))

    def counts(self) -> dict:
        return {name: len(s) for name, s in zip(PATH_NAMES, self.edge_sets)}


def template_triangles(template: Template) -> np.ndarray:
    """(T, 3) triangles of the template's faces."""
    return quads_to_triangles(template.face_vertex_counts, template.face_vertices)


def silhouette_contour(template: Template, vertices: np.ndarray, camera: PinholeCamera,
                       joints_xy: dict) -> np.ndarray:
    """The template rendered white on black: its ordered outer contour (K, 2), head first."""
    xy, z = camera.project(vertices)
    raster = rasterize(xy, z, template_triangles(template), width=camera.width, height=camera.height)
    mask = raster.covered
    if mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any():
        raise HumanModelError("the template does not fit the anchor camera's view; expected a standing adult")
    pieces = silhouette_pieces(mask, joints_xy)
    if len(pieces) > 1:
        raise HumanModelError(f"the template's mesh, seen from the front, falls into {len(pieces)} separate pieces "
                              f"({'; '.join(pieces)}): a capture's outline is one piece, so it cannot be matched to "
                              "them; make the body's parts touch or overlap as a body's do (the head on the neck, "
                              "the legs on the hips, the arms on the shoulders)")
    return order_contour(outer_contour(mask), head_xy=joints_xy["Head"])


#: A separate piece of the template's front silhouette counts when it holds this share of its area.
PIECE_SHARE = 0.01


def silhouette_pieces(mask: np.ndarray, joints_xy: dict) -> list[str]:
    """The front silhouette's separate pieces (8-connected, each ≥ :data:`PIECE_SHARE` of the area), each
    described by the (projected) joints it holds: "one holding Head", "one holding HipLeft, KneeLeft, AnkleLeft"."""
    import cv2

    n, label, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    big = [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= PIECE_SHARE * max(int(mask.sum()), 1)]
    out = []
    h, w = mask.shape
    for k in big:
        inside = []
        for name, xy in joints_xy.items():
            x, y = int(round(float(xy[0]))), int(round(float(xy[1])))
            if 0 <= x < w and 0 <= y < h and label[y, x] == k:
                inside.append(name)
        out.append("one with no joint" if not inside else
                   f"one holding {', '.join(inside[:3])}{', …' if len(inside) > 3 else ''}")
    return out


def _neighbours(template: Template) -> list[set]:
    """One-ring vertex neighbours from the polygon edges."""
    counts = template.face_vertex_counts
    fv = template.face_vertices
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    nxt = np.arange(len(fv)) + 1
    ends = starts + counts
    nxt[ends - 1] = starts
    a, b = fv, fv[nxt]
    nb = [set() for _ in range(template.n_vertices)]
    for u, v in zip(a.tolist(), b.tolist()):
        nb[u].add(v)
        nb[v].add(u)
    return nb


def remove_false_anchors(candidates: np.ndarray, distance: np.ndarray, neighbours: list[set]) -> np.ndarray:
    """Drop false anchor candidates as in Fig. 5.2.

    A candidate D is false when more than two of its neighbours are
    candidates, among them a B nearer the contour than D and two others A and
    C that are not connected to each other.

    Parameters
    ----------
    candidates : (N,) int64
        Candidate vertex indices.
    distance : (N,) float64
        Their projected distance to the contour, pixels.
    neighbours : list of set
        Vertex one-rings.
    """
    is_cand = {int(v): float(d) for v, d in zip(candidates, distance)}
    keep = []
    for v in candidates.tolist():
        ring = [u for u in neighbours[v] if u in is_cand]
        false = False
        if len(ring) > 2:
            for b in ring:
                if is_cand[b] >= is_cand[v]:
                    continue
                others = [u for u in ring if u != b]
                if any(c not in neighbours[a] for i, a in enumerate(others) for c in others[i + 1:]):
                    false = True
                    break
        if not false:
            keep.append(v)
    return np.asarray(keep, np.int64)


def find_anchors(template: Template, *, params: AnchorParams = AnchorParams()) -> Anchors:
    """Edge and end anchors of a template in its rest pose (§5.2.1)."""
    v = template.vertices
    camera = front_camera(v, distance=params.distance_m, focal=params.focal_px, width=params.width,
                          height=params.height)
    jxy, jz = camera.project(template.joint_positions())
    joints_xy = {name: jxy[i] for i, name in enumerate(JOINT_NAMES)}
    contour = silhouette_contour(template, v, camera, joints_xy)
    scale = pixel_scale(float(np.median(jz)), params.focal_px, params=params.segmentation)
    try:
        seg = segment_contour(contour, joints_xy, scale=scale, params=params.segmentation)
    except HumanModelError as err:
        # the segmentation words its refusals for a capture; here the outline is the template's own
        what = str(err).split(":")[0].replace("the person's", "the template's")
        raise HumanModelError(f"the template's own outline, seen from the front, cannot be cut into the body "
                              f"parts a capture's outline is matched to: {what}; expected a body standing in the "
                              "initial pose, arms held out from the body and legs apart, its joints inside the "
                              "mesh (check the rig's bones sit in the mesh and the pose)") from err

    end_sets = {part: template.part_vertices(part, threshold=params.end_part_threshold) for part in END_PARTS}
    on_end = np.zeros(template.n_vertices, bool)
    for idx in end_sets.values():
        on_end[idx] = True

    vxy, _ = camera.project(v)
    dist, _ = cKDTree(contour).query(vxy)
    cand = np.flatnonzero((dist <= params.contour_tolerance_px) & ~on_end)
    cand = remove_false_anchors(cand, dist[cand], _neighbours(template))

    # Each anchor joins the path of its nearest resampled contour point; anchors
    # nearest a removed head/hand/foot point are dropped. Resampled indices
    # increase along the contour, so sorting by them orders each set.
    _, nearest = cKDTree(seg.points).query(vxy[cand])
    label = seg.labels[nearest]
    sets, where = [], []
    for k in range(len(PATH_NAMES)):
        sel = np.flatnonzero(label == k)
        # best candidate (nearest the contour) per contour point, then one per `spacing_intervals` points
        sel = sel[np.lexsort((cand[sel], dist[cand[sel]], nearest[sel]))]
        sel = sel[np.r_[True, np.diff(nearest[sel]) > 0]]
        keep, last = [], -np.inf
        for j in sel.tolist():
            if nearest[j] - last >= params.spacing_intervals:
                keep.append(j)
                last = nearest[j]
        sets.append(cand[keep])
        where.append(nearest[keep])
    empty = [PATH_NAMES[k] for k, s in enumerate(sets) if len(s) == 0]
    if empty:
        raise HumanModelError(f"the template has no edge anchors on {empty}; expected it in the initial pose")
    return Anchors(edge_sets=tuple(sets), end_sets=end_sets, edge_contour_index=tuple(where),
                   contour=seg.points, corners={n: seg.points[i].copy() for n, i in seg.corners.items()},
                   camera=camera,
                   mesh_hash=mesh_hash(template.vertices, template.face_vertex_counts, template.face_vertices))


def cache_key(template: Template, params: AnchorParams) -> str:
    h = hashlib.sha256()
    h.update(mesh_hash(template.vertices, template.face_vertex_counts, template.face_vertices).encode())
    h.update(params.key().encode())
    h.update(str(ANCHORS_FORMAT).encode())
    return h.hexdigest()


def save_anchors(anchors: Anchors, path: str | pathlib.Path, key: str) -> None:
    """Write anchors to an ``.npz`` tagged with its cache ``key``."""
    arrays = {"key": np.asarray(key), "mesh_hash": np.asarray(anchors.mesh_hash),
              "contour": anchors.contour, "camera_matrix": anchors.camera.matrix,
              "camera_size": np.asarray([anchors.camera.width, anchors.camera.height]),
              "camera_rotation": anchors.camera.rotation, "camera_translation": anchors.camera.translation}
    for k, (s, w) in enumerate(zip(anchors.edge_sets, anchors.edge_contour_index)):
        arrays[f"edge_{k}"] = s
        arrays[f"edge_contour_{k}"] = w
    for part, s in anchors.end_sets.items():
        arrays[f"end_{part}"] = s
    for name, xy in anchors.corners.items():
        arrays[f"corner_{name}"] = xy
    save_npz(path, arrays)


def load_anchors(path: str | pathlib.Path, key: str) -> Anchors | None:
    """Anchors cached at ``path`` if their key is ``key``, else None (also for a damaged cache file)."""
    path = pathlib.Path(path)
    if not user_files.is_file(path, "an anchors cache file"):
        return None
    try:
        data = load_npz(path)
        if str(data.get("key", "")) != key:
            return None
        w, h = (int(x) for x in data["camera_size"])
        camera = PinholeCamera(data["camera_matrix"], w, h, data["camera_rotation"], data["camera_translation"])
        n_sets = len(PATH_NAMES)
        return Anchors(edge_sets=tuple(data[f"edge_{k}"] for k in range(n_sets)),
                       end_sets={p: data[f"end_{p}"] for p in END_PARTS},
                       edge_contour_index=tuple(data[f"edge_contour_{k}"] for k in range(n_sets)),
                       contour=data["contour"],
                       corners={k[len("corner_"):]: v for k, v in data.items() if k.startswith("corner_")},
                       camera=camera, mesh_hash=str(data["mesh_hash"]))
    except (HumanModelError, KeyError, ValueError, TypeError):
        return None  # damaged or from another version: recomputed and rewritten by anchors_for


def anchors_for(template: Template, *, cache_path: str | pathlib.Path | None = None,
                params: AnchorParams = AnchorParams()) -> Anchors:
    """The template's anchors, from the cache when it matches the mesh and parameters, else computed and cached."""
    key = cache_key(template, params)
    if cache_path is not None:
        cached = load_anchors(cache_path, key)
        if cached is not None:
            return cached
    anchors = find_anchors(template, params=params)
    if cache_path is not None:
        save_anchors(anchors, cache_path, key)
    return anchors
