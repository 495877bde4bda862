"""Benchmark of the mean-value deformation engine (issue 7) on the shipped template.

Anchors: the template's own anchor file (edge anchors + end anchors of head,
hands and feet) when it exists and matches the mesh, else a silhouette-like set
chosen here. Targets: the reshaping stage's contour-matched anchor targets
of the 10 benchmark participants; without them (no reshaping stage or other
anchors), SYNTHETIC pseudo-participants made by smooth anchor displacements
(hip widening, arm thickening, height scale), seeded.
"""
from __future__ import annotations

import time

import numpy as np

from benchmarks.common import PARTICIPANT_COUNT, PARTICIPANT_SEED, Section, md_table, timed

from humanmodel_addon.core import mean_value as mv
from humanmodel_addon.core.mean_value import decoding

#: Schedules compared. "fast" is the schedule this engine recommends (mv.RECOMMENDED:
#: splits, then up to 24 full-mesh steps, LU of the Gauss-Newton Hessian at steps 1-2 and
#: L-BFGS corrections from the last 16 steps, stop when a step gains < 1e-12 of G);
#: "dissertation" is §3.5.4 literally (GN x7 after every 3% of splits, 4 Gauss-Seidel
#: sweeps); "flat" is the non-hierarchical Gauss-Newton from the template's coordinates,
#: run as the dissertation's 9 iterations and to convergence.
FAST = mv.RECOMMENDED
#: The engine's previous recommendation (4 GN steps, LU at steps 1-2, chord steps 3-4).
FAST_CHORD = mv.MeanValueParams(schedule="fast", direct=True, final_gn_iterations=4, refactor_steps=2)
FLAT = mv.MeanValueParams(schedule="flat", direct=True, reuse_factorisation=False, flat_iterations=9)
#: Flat GN to convergence: until a step gains < 1e-12 of G or the line search finds no decrease (cap 40).
FLAT_CONVERGED = mv.MeanValueParams(schedule="flat", direct=True, reuse_factorisation=False, flat_iterations=40,
                                    rel_tol=1e-12)
DISSERTATION = mv.MeanValueParams(schedule="dissertation")
#: The literal schedule takes ~17 s per participant, flat GN to convergence 2-5 s: run them on this many.
DISSERTATION_PARTICIPANTS = 3


def template_anchors(repo_root, V, counts, corners):
    """Anchor indices (the shipped template's edge and end anchors) and where they came from."""
    path = repo_root / "templates" / "human_template.anchors.npz"
    with np.load(path, allow_pickle=False) as z:
        keys = [k for k in z.files if (k.startswith("edge_") and not k.startswith("edge_contour"))
                or k.startswith("end_")]
        idx = np.unique(np.concatenate([z[k] for k in keys]))
    if idx.size < 3 or idx.max() >= V.shape[0]:
        raise ValueError(f"{path}: its anchors do not fit the template's {V.shape[0]} vertices")
    return idx.astype(np.int64), f"templates/human_template.anchors.npz ({len(keys)} edge/end groups)"


def pseudo_participants(V, anchors, *, seed=PARTICIPANT_SEED, count=PARTICIPANT_COUNT):
    """Smooth anchor displacements, one per synthetic participant.

    Each participant: hips widened by ~10% (x scale in a Gaussian band around hip
    height), arms thickened (radial scale about the arm's axis) and an overall
    height scale. Returns a list of (description, (A, 3) targets).
    """
    rng = np.random.default_rng(seed)
    P = V[anchors]
    zmin, h = V[:, 2].min(), np.ptp(V[:, 2])
    hip_z = zmin + 0.53 * h
    shoulder_z = zmin + 0.80 * h
    out = []
    for k in range(count):
        hip = 0.10 * (1.0 + 0.3 * rng.standard_normal()) if k else 0.10
        arm = 0.10 * rng.random()
        height = 1.0 + 0.04 * rng.standard_normal()
        X = P.copy()
        band = np.exp(-((P[:, 2] - hip_z) / (0.08 * h)) ** 2)
        X[:, 0] *= 1.0 + hip * band
        # arms: beyond the shoulders in |x|, around the shoulder height line
        arm_w = np.clip((np.abs(P[:, 0]) - 0.18) / 0.1, 0, 1) * np.exp(-((P[:, 2] - shoulder_z) / (0.1 * h)) ** 2)
        axis_z = shoulder_z
        X[:, 2] = axis_z + (X[:, 2] - axis_z) * (1.0 + arm * arm_w)
        X[:, 1] *= 1.0 + arm * arm_w
        X[:, 2] = zmin + (X[:, 2] - zmin) * height
        out.append((f"hips +{100 * hip:.0f}%, arms +{100 * arm:.0f}%, height x{height:.3f}", X))
    return out


def _triangulate(counts, corners):
    start = np.cumsum(counts) - counts
    tris = [np.stack([corners[start[counts > 2]], corners[start[counts > 2] + i], corners[start[counts > 2] + i + 1]], 1)
            [counts[counts > 2] > i + 1] for i in range(1, int(counts.max()) - 1)]
    return np.concatenate(tris).astype(np.int32)


def _peer_arap(V, tris, anchors, targets):
    import igl
    arap = igl.ARAP(V, tris, 3, anchors.astype(np.int32).reshape(-1, 1), max_iter=10)
    return np.asarray(arap.solve(targets, V.copy()))


def reshaping_targets(ctx, anchors):
    """The benchmark participants' anchor targets from the reshaping stage (ours), when they match these anchors."""
    from benchmarks.runs import prepared, results

    if not np.array_equal(np.unique(anchors), prepared(ctx).encoding.anchor_indices):
        return [], ""
    people = [(f"participant {i + 1} (reshaping targets)", res.reshape.anchor_targets)
              for i, res in enumerate(results(ctx, "ours")) if not isinstance(res, Exception)]
    return people, "the reshaping stage's anchor targets for the benchmark participants (mode 'ours')"


def run(ctx) -> Section:
    path = ctx.repo_root / "templates" / "human_template.npz"
    if not path.exists():
        return Section("mean_value", {"skipped": "templates/human_template.npz is missing"}, "template missing\n")
    with np.load(path, allow_pickle=False) as z:
        V, counts, corners = z["vertices"], z["face_vertex_counts"], z["face_vertices"]
    anchors, anchor_source = template_anchors(ctx.repo_root, V, counts, corners)
    size = float(np.ptp(V, axis=0).max())
    enc, t_encode = timed(mv.encode, V, counts, corners, anchors)
    cache = ctx.out_dir / "mean_value_template.npz"
    mv.save_encoding(enc, cache)
    h = mv.mesh_hash(V, counts, corners)
    enc, t_load = timed(mv.load_encoding, cache, mesh_hash=h, anchor_indices=anchors, repeat=3)
    rows = {"vertices": int(V.shape[0]), "faces": int(counts.size), "anchors": int(anchors.size),
            "anchor_source": anchor_source, "targets": "synthetic pseudo-participants (smooth anchor displacements)",
            "hierarchy_rounds": enc.n_rounds, "base_mesh_vertices": int(enc.base_present.sum()),
            "encode_s": t_encode, "cache_load_s": t_load, "cache_mb": cache.stat().st_size / 1e6}
    # Invariants on the template.
    same = mv.decode(enc, V[anchors], params=FAST)
    rng = np.random.default_rng(PARTICIPANT_SEED)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))
    sim = mv.decode(enc, 1.3 * V[anchors] @ Q.T + 0.2, params=FAST)
    rows["unchanged_max_err_rel"] = float(np.abs(same.vertices - V).max() / size)
    rows["similarity_max_dev_rel"] = float(np.abs(sim.vertices - (1.3 * V @ Q.T + 0.2)).max() / (1.3 * size))

    tris = _triangulate(counts, corners)
    free = np.ones(V.shape[0], bool)
    free[anchors] = False
    G_full = decoding.Objective(enc.full_rings(), free)
    people, target_source = reshaping_targets(ctx, anchors)
    if not people:
        people, target_source = pseudo_participants(V, anchors), rows["targets"]
    rows["targets"] = target_source
    table = []
    per = []
    for k, (desc, A) in enumerate(people):
        fast, t_fast = timed(mv.decode, enc, A, params=FAST, repeat=3)
        chord = mv.decode(enc, A, params=FAST_CHORD)
        flat, t_flat = timed(mv.decode, enc, A, params=FLAT)
        Xp, t_peer = timed(_peer_arap, V, tris, anchors, A)
        g_peer = G_full.value(Xp)
        entry = {"participant": k, "targets": desc, "fast_s": t_fast, "fast_G": fast.g,
                 "fast_steps": len(fast.g_history), "fast_chord_G": chord.g, "flat_s": t_flat,
                 "flat_G": flat.g, "arap_s": t_peer, "arap_G": g_peer,
                 "fast_change": mv.ring_encoding_change(enc, fast.vertices),
                 "arap_change": mv.ring_encoding_change(enc, Xp)}
        if k < DISSERTATION_PARTICIPANTS:
            conv, t_conv = timed(mv.decode, enc, A, params=FLAT_CONVERGED)
            dis, t_dis = timed(mv.decode, enc, A, params=DISSERTATION)
            entry.update(flat_conv_s=t_conv, flat_conv_G=conv.g, flat_conv_steps=len(conv.g_history),
                         dissertation_s=t_dis, dissertation_G=dis.g,
                         dissertation_phases={p: v for p, v in dis.timings.items()})
        per.append(entry)
        table.append([k, desc, t_fast, entry["fast_steps"], fast.g, t_flat, flat.g, f"{fast.g / flat.g - 1:+.2e}",
                      entry.get("flat_conv_s", "-"), entry.get("flat_conv_steps", "-"), entry.get("flat_conv_G", "-"),
                      entry.get("dissertation_s", "-"), entry.get("dissertation_G", "-"), t_peer, g_peer,
                      entry["fast_change"]["angle_rms_deg"], entry["arap_change"]["angle_rms_deg"]])
    rows["participants"] = per
    fs = [p["fast_s"] for p in per]
    rows["fast_decode_s_median"] = float(np.median(fs))
    rows["fast_decode_s_max"] = float(np.max(fs))
    dis = [p for p in per if "dissertation_G" in p]
    rows["fast_G_le_dissertation_G"] = bool(all(p["fast_G"] <= p["dissertation_G"] for p in dis))
    rows["fast_G_le_flat_G_all"] = bool(all(p["fast_G"] <= p["flat_G"] * (1 + 1e-9) for p in per))
    rows["fast_over_flat_G_max"] = float(max(p["fast_G"] / p["flat_G"] for p in per))
    rows["fast_chord_over_flat_G_max"] = float(max(p["fast_chord_G"] / p["flat_G"] for p in per))
    rows["fast_over_flat_converged_G_max"] = float(max((p["fast_G"] / p["flat_conv_G"] for p in dis), default=np.nan))
    goal = [["encoding (s)", t_encode, "<= 5"],
            ["decode, fast schedule, median / max over 10 (s; each the median of 3 runs)", f"{np.median(fs):.3f} / {np.max(fs):.3f}", "<= 1"],
            ["G(V') fast <= G(V') flat GN, 9 iterations (within 1e-9 rel.) for all 10",
             str(rows["fast_G_le_flat_G_all"]), "True"],
            ["max over 10 of G(V') fast / G(V') flat GN 9 it. - 1", f"{rows['fast_over_flat_G_max'] - 1:.2e}",
             "<= 0 (rounding: ~1e-13)"],
            [f"max over participants 0-{len(dis) - 1} of G(V') fast / G(V') flat GN to convergence - 1",
             f"{rows['fast_over_flat_converged_G_max'] - 1:.2e}", "(for reference: flat GN past the dissertation's 9 iterations)"],
            ["(previous fast: 4 GN steps, chord) max over 10 of G / G flat 9 it. - 1",
             f"{rows['fast_chord_over_flat_G_max'] - 1:.2e}", "(for comparison)"],
            [f"G(V') fast <= G(V') dissertation schedule, participants 0-{len(dis) - 1}",
             str(rows["fast_G_le_dissertation_G"]), "True (required for a different schedule)"],
            ["unchanged anchors: max error / mesh size", rows["unchanged_max_err_rel"], "<= 1e-9"],
            ["similarity anchors: max deviation / mesh size", rows["similarity_max_dev_rel"], "<= 1e-6"]]
    md = (f"Template: {V.shape[0]} vertices, {counts.size} faces; {anchors.size} anchors from {anchor_source}. "
          f"Hierarchy: {enc.n_rounds} rounds down to a base mesh of {int(enc.base_present.sum())} vertices. "
          f"Cache {rows['cache_mb']:.1f} MB, loaded in {t_load:.3f} s.\n\n"
          f"Targets: {rows['targets']}.\n\n"
          + md_table(["measure", "measured", "goal"], goal)
          + f"\nSchedules: fast = splits then at most {FAST.final_gn_iterations} full-mesh steps: sparse LU of the Gauss-Newton Hessian at steps 1-2, "
          "L-BFGS corrections from the last 16 steps on top of it, bisection line search, stop when a step gains < 1e-12 of G; "
          "flat 9 = 9 Gauss-Newton steps (sparse LU refactored every step) from the template's coordinates, no hierarchy; "
          "flat conv. = the same to convergence: until a step gains < 1e-12 of G or the line search finds no decrease, at "
          f"most 40 steps (first {DISSERTATION_PARTICIPANTS} participants); dissertation = GN x7 after every 3% of splits "
          f"then 4 Gauss-Seidel sweeps (CG solves; first {DISSERTATION_PARTICIPANTS} participants); ARAP = "
          "libigl 2.5.1 ARAP (default energy, 10 iterations) of the same anchors on the triangulated mesh. "
          "'angle change' = RMS change (degrees) of the angle between each edge and its vertex's "
          "projection-plane normal, measured by re-encoding the result.\n\n"
          + md_table(["#", "targets", "fast s", "fast steps", "fast G", "flat 9 s", "flat 9 G", "fast/flat 9 - 1",
                      "flat conv. s", "flat conv. steps", "flat conv. G", "diss. s", "diss. G", "ARAP s",
                      "ARAP G", "fast angle change", "ARAP angle change"], table))
    return Section("mean_value", rows, md)
