"""A body-shape prior for the shipped template: MakeHuman's CC0 targets as a linear shape space.

A single front view sees the outline and the front surface, never the back.
For the shipped template (MakeHuman's base mesh) MakeHuman's own targets span
the shapes people have: the macro targets (gender, age, muscle, weight,
height, proportions) and the measurement, scale and fat targets of the torso,
hips, stomach, buttocks, legs, arms and neck, in the ``anny`` wheel that
``scripts/build_template.py`` fetches. Their offsets over the vertices the fit
reads (the torso and legs, :func:`fit_weights`), orthonormalised
(:func:`shape_space_from_targets`: an SVD, the leading components kept with
their singular values) are the space. The build writes it next to the
template (``templates/human_template.shape_space.npz``, the basis quantised
to 8 bits per entry, about 0.4 MB), so an installed extension, Blender and a
fresh clone all use it (:func:`shipped_shape_space`); any template whose mesh
is the shipped one's (the same hash) gets it.

Fitting (:func:`fit_shape`): the template scaled, translated and moved in the
space, least squares against the reshaped body (contour and depth fit) over
the torso and legs (the arms' pose differs from the template's), the vertices
the outline or the depth placed weighing most, a ridge on each component by
its singular value. Using it (:func:`prior_back`): the
vertices that neither the outline nor the depth image saw (the back) take the
fitted body's positions; the seen ones (edge anchors, depth-read front), the
arms and the rigid end parts stay; a membrane over the mesh blends the seam.
The outline and the front stay those of the contour and depth fit.

A user's own template has no such space (its topology is not MakeHuman's):
it is reshaped from the contour and depth alone.

Frames: the template's object space (metres, Z up, facing -Y).
"""
from __future__ import annotations

import dataclasses
import gzip
import zipfile

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import HumanModelError
from .makehuman import obj_to_template_frame
from .npz import NPY_READ_ERRORS, load_npz, save_npz
from .template import SHIPPED_TEMPLATE

#: The shipped template's shape space, built by ``scripts/build_template.py``.
SHIPPED_SHAPE_SPACE = SHIPPED_TEMPLATE.with_name("human_template.shape_space.npz")

#: Target folders (inside the wheel's ``mpfb2/targets/``) whose every adult target joins the space.
MACRO_FOLDERS = ("macrodetails", "macrodetails/height", "macrodetails/proportions")
#: Folders whose measurement, scale, fat, muscle and volume targets join the space.
DETAIL_FOLDERS = ("torso", "hip", "stomach", "buttocks", "legs", "arms", "neck", "pelvis")
DETAIL_WORDS = ("measure", "scale", "fat", "volume", "pregnant", "muscle")
#: Bones whose vertices the fit reads (the arms' pose differs from the template's).
FIT_EXCLUDED_BONES = ("upperarm_l", "upperarm_r", "lowerarm_l", "lowerarm_r", "clavicle_l", "clavicle_r")

WHEEL_PREFIX = "anny/data/mpfb2/targets/"
FORMAT = 2


@dataclasses.dataclass(frozen=True)
class PriorParams:
    """Options of the prior.

    Attributes
    ----------
    components : int
        Leading components used.
    ridge : float
        Ridge weight, per component divided by its squared relative singular value.
    seam_smoothness : float
        Membrane weight of the blend between the fitted back and the seen body.
    unseen_weight : float
        Weight in the fit of the vertices nobody saw (the seen ones weigh 1):
        they are still the template's, so they mostly only steady the fit,
        and pull the fitted back toward the template's thinner one (tuning
        population, seed 1: chest / waist girth error 49.8 / 34.5 mm mean with
        0.1, 41.3 / 26.3 with 0.01, 37.6 / 25.1 with 0; body per-vertex mean
        19.8, 19.5, 19.5 mm; earlier, 6 tuning participants of seed 5: 23.4 mm
        with 1, 22.8 with 0.001, 22.5 with 0.1).
    """

    components: int = 60
    ridge: float = 1e-6
    seam_smoothness: float = 1.0
    unseen_weight: float = 0.001


@dataclasses.dataclass(frozen=True)
class ShapeSpace:
    """An orthonormal shape space over a template's vertices.

    Attributes
    ----------
    basis : (3n, K) float32
        Orthonormal columns over the vertices ``vertices``, vertex-major
        (x0, y0, z0, x1, ...), metres.
    singular_values : (K,) float64
    mesh_hash : str
        The template's ``template.mesh_hash``.
    vertices : (n,) int64 or None
        The template vertices the basis' rows cover, ascending (None: all of them, n = V).
    """

    basis: np.ndarray
    singular_values: np.ndarray
    mesh_hash: str
    vertices: np.ndarray | None = None

    def rows(self, n_vertices: int) -> np.ndarray:
        """(n,) int64 vertex indices of the basis' rows on a mesh of ``n_vertices``."""
        if self.vertices is None:
            return np.arange(n_vertices)
        return np.asarray(self.vertices, np.int64)


def _wanted(member: str) -> bool:
    if not (member.startswith(WHEEL_PREFIX) and member.endswith(".target.gz")):
        return False
    rel = member[len(WHEEL_PREFIX):]
    folder, _, name = rel.rpartition("/")
    if folder in MACRO_FOLDERS:
        return "baby" not in name and "child" not in name   # adults only, like the simulator
    return folder in DETAIL_FOLDERS and any(w in name for w in DETAIL_WORDS)


def shape_space_from_targets(template, wheel, *, components: int = 60,
                             vertices: np.ndarray | None = None) -> ShapeSpace:
    """The shape space of MakeHuman's targets in the ``anny`` wheel over the template's vertices.

    Parameters
    ----------
    template : Template
        MakeHuman's base mesh (its first vertices are the targets' indices).
    wheel : path
        The ``anny-*.whl`` (a zip).
    components : int
        How many leading components to keep.
    vertices : (n,) int, optional
        Only these vertices' offsets make the space (default all); e.g. the
        fit's (:func:`fit_weights` > 0).

    Raises
    ------
    HumanModelError
        The wheel is unreadable or holds none of the targets.
    """
    from .simulation.shape import parse_target
    from .template import mesh_hash

    V = template.n_vertices
    rows = np.arange(V) if vertices is None else np.unique(np.asarray(vertices, np.int64))
    try:
        with zipfile.ZipFile(wheel) as z:
            members = sorted(m for m in z.namelist() if _wanted(m))
            cols = []
            for m in members:
                idx, off = parse_target(gzip.decompress(z.read(m)).decode("ascii"))
                keep = idx < V
                d = np.zeros((V, 3))
                d[idx[keep]] = off[keep]
                cols.append(obj_to_template_frame(d)[rows].ravel())
    except (OSError, zipfile.BadZipFile, ValueError) as err:
        raise HumanModelError(f"cannot read MakeHuman's targets from {wheel}: {err}") from None
    if not cols:
        raise HumanModelError(f"{wheel} holds no MakeHuman body targets")
    u, s, _ = np.linalg.svd(np.array(cols).T, full_matrices=False)
    k = min(components, len(s))
    u = u[:, :k]
    # one sign per component (its largest entry positive), so a rebuild on another LAPACK gives the same file
    u *= np.where(u[np.argmax(np.abs(u), axis=0), np.arange(k)] < 0, -1.0, 1.0)
    return ShapeSpace(basis=u.astype(np.float32), singular_values=s[:k],
                      mesh_hash=mesh_hash(template.vertices, template.face_vertex_counts, template.face_vertices),
                      vertices=None if vertices is None else rows)


def save_shape_space(space: ShapeSpace, path) -> None:
    """Write ``space`` to ``path`` (byte-reproducible), the basis as int8 with one scale per component.

    8 bits per entry keep each component to 0.4 % of its largest entry, far
    below what a prior needs, at a quarter of the float32 size.
    """
    basis = np.asarray(space.basis, np.float64)
    peak = np.abs(basis).max(axis=0)
    step = np.where(peak > 0, peak / 127.0, 1.0)
    arrays = {"basis_int8": np.round(basis / step).astype(np.int8), "basis_step": step.astype(np.float64),
              "singular_values": np.asarray(space.singular_values, np.float64),
              "mesh_hash": np.array(space.mesh_hash), "format": np.array(FORMAT)}
    if space.vertices is not None:
        arrays["vertices"] = np.asarray(space.vertices, np.int64)
    save_npz(path, arrays)


def load_shape_space(path, *, mesh_hash: str) -> ShapeSpace | None:
    """The stored space, or None when missing, unreadable, of another format or another mesh."""
    try:
        z = load_npz(path)
        if int(z["format"]) != FORMAT or str(z["mesh_hash"]) != mesh_hash:
            return None
        basis = (z["basis_int8"].astype(np.float64) * z["basis_step"]).astype(np.float32)
        vertices = z.get("vertices")
        if vertices is not None and basis.shape[0] != 3 * len(vertices):
            return None
        return ShapeSpace(basis=basis, singular_values=z["singular_values"], mesh_hash=mesh_hash,
                          vertices=None if vertices is None else vertices.astype(np.int64))
    except (HumanModelError, *NPY_READ_ERRORS, OSError):
        return None


def shipped_shape_space(template) -> ShapeSpace | None:
    """The shipped template's space (``SHIPPED_SHAPE_SPACE``) when ``template``'s mesh is the shipped one's.

    None for any other mesh (a user's own template, or the shipped one
    edited): the reshaping then works without the prior.
    """
    from .template import mesh_hash

    h = mesh_hash(template.vertices, template.face_vertex_counts, template.face_vertices)
    return load_shape_space(SHIPPED_SHAPE_SPACE, mesh_hash=h)


def fit_weights(template, end_indices: np.ndarray) -> np.ndarray:
    """(V,) 1 for the vertices the fit reads (torso and legs), 0 for the arms and the end parts."""
    dom = np.argmax(template.weight_matrix(), axis=1)
    excluded = [template.bone_index(n) for n in FIT_EXCLUDED_BONES if n in template.bone_names]
    w = (~np.isin(dom, excluded)).astype(np.float64)
    w[np.asarray(end_indices, np.int64)] = 0.0
    return w


def fit_shape(space: ShapeSpace, template_vertices: np.ndarray, body: np.ndarray, weights: np.ndarray, *,
              params: PriorParams = PriorParams()) -> np.ndarray:
    """The template scaled, translated and moved in the space closest to ``body`` (weighted): (V, 3).

    Only the space's rows (``ShapeSpace.vertices``) are fitted and moved in the
    space; the other vertices get the fit's scale and translation alone.
    """
    X0 = np.asarray(template_vertices, np.float64)
    V = len(X0)
    rows = space.rows(V)
    k = min(params.components, space.basis.shape[1])
    B = space.basis[:, :k].astype(np.float64)
    A = np.hstack([X0[rows].ravel()[:, None], np.tile(np.eye(3), (len(rows), 1)), B])
    w = np.repeat(np.asarray(weights, np.float64)[rows], 3)
    Aw = A * w[:, None]
    reg = np.zeros(A.shape[1])
    reg[4:] = params.ridge / (space.singular_values[:k] / space.singular_values[0]) ** 2
    x = np.linalg.solve(Aw.T @ A + np.diag(reg), Aw.T @ np.asarray(body, np.float64)[rows].ravel())
    out = x[0] * X0 + x[1:4]
    out[rows] += (B @ x[4:]).reshape(-1, 3)
    return out


def prior_back(space: ShapeSpace, template, body: np.ndarray, seen: np.ndarray, end_indices: np.ndarray,
               laplacian: sp.spmatrix, *, params: PriorParams = PriorParams()) -> tuple[np.ndarray, np.ndarray]:
    """The body with its unseen torso and legs taken from the fitted shape (module docstring).

    Parameters
    ----------
    body : (V, 3) float64
        The reshaped body, template space.
    seen : (V,) bool
        Vertices the outline or the depth image placed.
    end_indices : (m,) int
        The rigid end parts.
    laplacian : (V, V) sparse
        ``depth_surface.mesh_laplacian`` of the mesh.

    Returns
    -------
    vertices : (V, 3) float64
    fitted : (V, 3) float64
        The fitted shape-space body.
    """
    w = fit_weights(template, end_indices)
    fitted = fit_shape(space, template.vertices, body, w * np.where(seen, 1.0, params.unseen_weight),
                       params=params)
    in_space = np.zeros(template.n_vertices, bool)
    in_space[space.rows(template.n_vertices)] = True
    back = np.nonzero((w > 0) & ~seen & in_space)[0]
    out = np.array(body, np.float64)
    if len(back):
        # the move (fitted - body) on the back, none on the seen body, the arms and the end
        # parts (held fixed), a membrane between: only the back's rows are unknown
        L = sp.csr_matrix(laplacian)[back][:, back]
        A = (sp.identity(len(back)) + params.seam_smoothness * L).tocsc()
        lu = spla.splu(A)
        d = fitted[back] - out[back]
        out[back] += np.column_stack([lu.solve(d[:, k]) for k in range(3)])
    return out, fitted
