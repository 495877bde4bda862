"""Mesh data <-> numpy, in bulk (``foreach_get``/``foreach_set``), no per-vertex Python loops where avoidable.

Positions are the mesh's object space, float32 inside Blender; the arrays
returned here are float64 unless stated.
"""
from __future__ import annotations

import bpy
import numpy as np


def read_vertices(mesh: bpy.types.Mesh) -> np.ndarray:
    """(V, 3) float64 vertex positions."""
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64)


def read_evaluated_vertices(obj: bpy.types.Object) -> np.ndarray:
    """(V, 3) float64 positions of an object's mesh after its modifiers (e.g. the Armature), object space."""
    deps = bpy.context.evaluated_depsgraph_get()
    deps.update()
    ev = obj.evaluated_get(deps)
    mesh = ev.to_mesh()
    try:
        return read_vertices(mesh)
    finally:
        ev.to_mesh_clear()


def write_vertices(mesh: bpy.types.Mesh, vertices: np.ndarray) -> None:
    """Set every vertex position (object space) and tag the mesh for redraw."""
    mesh.vertices.foreach_set("co", np.ascontiguousarray(vertices, np.float32).ravel())
    mesh.update()


def read_key(key: bpy.types.ShapeKey) -> np.ndarray:
    """(V, 3) float32 positions of one shape key."""
    co = np.empty(len(key.data) * 3, np.float32)
    key.data.foreach_get("co", co)
    return co.reshape(-1, 3)


def write_key(key: bpy.types.ShapeKey, co: np.ndarray) -> None:
    key.data.foreach_set("co", np.ascontiguousarray(co, np.float32).ravel())


def read_faces(mesh: bpy.types.Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Polygon layout: (F,) int32 corner counts and (L,) int32 corner vertices."""
    counts = np.empty(len(mesh.polygons), np.int32)
    mesh.polygons.foreach_get("loop_total", counts)
    loops = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", loops)
    return counts, loops


def read_uv(layer: bpy.types.MeshUVLoopLayer, n_loops: int) -> np.ndarray:
    """(L, 2) float32 per-corner UVs of one layer."""
    uv = np.empty(n_loops * 2, np.float32)
    layer.data.foreach_get("uv", uv)
    return uv.reshape(-1, 2)


def read_weights(obj: bpy.types.Object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Skinning weights as (vertex, group index, weight) triples, every nonzero entry.

    Returns
    -------
    vertex, group : (W,) int32
    weight : (W,) float64
    """
    vs, gs, ws = [], [], []
    for v in obj.data.vertices:
        for g in v.groups:
            if g.weight > 0:
                vs.append(v.index)
                gs.append(g.group)
                ws.append(g.weight)
    return np.asarray(vs, np.int32), np.asarray(gs, np.int32), np.asarray(ws, np.float64)


def loop_values(mesh: bpy.types.Mesh, per_vertex: np.ndarray) -> np.ndarray:
    """Per-vertex values spread to face corners: (L, k)."""
    _, loops = read_faces(mesh)
    return np.asarray(per_vertex)[loops]
