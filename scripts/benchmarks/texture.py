"""Benchmark section: the texture stage (dissertation §5.2, §6.3.3, Fig. 6.8; issue 9).

Rows, on the 10 simulated participants:

- Texture false-positive and false-negative rates of §6.3.3 for ours, the
  Kraevoy baseline and ours on the true contour, and for ours without
  retouching (Fig. 6.8 (a)).
- Beyond the dissertation: the mean colour error of the baked atlas on its
  observed texels against the simulator's true surface colours, and the share
  of the atlas that is observed, mirrored and pull-push filled.
- Seconds for projection, retouching and baking at 2048² (goal ≤ 1 s), the
  UV layout's one-off rasterisation separately (cached per template).

Operationalisation of §6.3.3 (the dissertation renders the textured model in
the capture camera and counts pixels):

- The model is rendered in the capture's color camera (reported calibration,
  as the pipeline sees it); a *model pixel* is one whose centre it covers.
- ``n_t`` = pixels inside the real contour = true alpha ≥ 0.5.
- False positive: a model pixel whose texture sample came from a background
  pixel, i.e. the true alpha < 0.5 at the image pixel its colour was taken
  from. For the baked atlas that pixel is the ``source_pixel`` of the texel
  the model pixel shows (texel by the rendered UV, nearest); pull-push texels
  blend person samples only and count as not background. For the per-vertex
  camera-UV layer it is the pixel at the interpolated camera UV. Without
  retouching it is the model pixel itself (the dissertation's plain
  projection, where background shows exactly outside the real contour).
- False negative: a pixel inside the real contour that the model does not
  cover (its texture does not show on the model).
- Both divided by ``n_t`` (:func:`core.evaluation.texture_false_rates`).

Colour error: each observed texel's surface point (its triangle and
barycentrics) is taken on the simulator's true mesh (same topology), projected
with the true color camera and depth-tested against the true mesh; where it
lands on a fully covered pixel (true alpha = 1) the atlas colour is compared
with the true unshaded surface colour there (``surface_color``) and with the
captured colour there (which includes the simulator's Lambert shading and
noise: the error a perfect geometry would leave is then only resampling and
noise). Mean absolute error per channel, 0..255.
"""
from __future__ import annotations

import time

import cv2
import numpy as np

from benchmarks import runs
from benchmarks.common import Section, md_table
from benchmarks.population import participants

from humanmodel_addon.core import evaluation, texture
from humanmodel_addon.core.camera import project_points, uv_to_pixels
from humanmodel_addon.core.raster import quads_to_triangles, rasterize
from humanmodel_addon.core.simulator import rendering_calibration

SIZE = 2048
GOAL_FP = 0.005
GOAL_TOTAL = 0.03
GOAL_SECONDS = 1.0
#: Table 6.3 / 6.4 means, for the report.
PAPER = {"ours": (0.014499, 0.045232), "kraevoy": (0.027560, 0.050814)}
MODES = ("ours", "kraevoy", "truth")
LABELS = {"ours": "ours", "kraevoy": "Kraevoy", "truth": "ours + true contour"}


# --------------------------------------------------------------------------------------------------
# pipeline runs (shared with the other sections, benchmarks/runs.py)

def _results(ctx, mode):
    """Per participant the run of ``mode`` (``runs.MODES``) without texture, and the prepared template."""
    return runs.results(ctx, mode), runs.prepared(ctx)


# --------------------------------------------------------------------------------------------------
# rendering the model

def _model_camera(template, reshape, capture):
    from humanmodel_addon.core.reshaping import model_camera_vertices

    return model_camera_vertices(reshape, template, capture)  # posed when it was reposed


def _render_corners(template, cam, matrix, width, height):
    """Raster of the model over face corners (so corner attributes such as UVs interpolate)."""
    corners = quads_to_triangles(template.face_vertex_counts, np.arange(len(template.face_vertices)))
    fv = template.face_vertices
    xy = project_points(cam, matrix)
    return rasterize(xy[fv], cam[fv, 2], corners, width=width, height=height)


def _texel_of(uv, size):
    xy = uv_to_pixels(uv, size, size)
    col = np.clip(np.rint(xy[:, 0]), 0, size - 1).astype(np.int64)
    row = np.clip(np.rint(xy[:, 1]), 0, size - 1).astype(np.int64)
    return row, col


def _shade_textured(raster, template, atlas):
    """RGB image of the model textured with the atlas (bilinear), black where empty."""
    S = atlas.shape[0]
    uv = raster.interpolate(template.face_uvs.astype(np.float64))
    xy = uv_to_pixels(uv, S, S)
    mx, my = xy[..., 0].astype(np.float32), xy[..., 1].astype(np.float32)
    img = cv2.remap(atlas, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    img[~raster.covered] = 0
    return img


# --------------------------------------------------------------------------------------------------
# metrics

def body_region(capture, truth):
    """(H, W) bool: the image less the head, hands and feet, which §6.3 leaves out of every evaluation.

    The end parts are cut by the segmentation's own rule (§5.3.1.2: within
    80/50 px, scaled by distance, of the neck/wrists/ankles in the direction of
    the head/hands/feet), on the simulator's true joints.
    """
    from humanmodel_addon.core.camera import depth_points_to_color
    from humanmodel_addon.core.segmentation import SegmentationParams, end_part_masks, pixel_scale
    from humanmodel_addon.core.skeleton import JOINT_NAMES

    H, W = truth.alpha.shape
    xy, z = depth_points_to_color(truth.joints, capture.calibration)
    joints_xy = {n: xy[i] for i, n in enumerate(JOINT_NAMES)}
    scale = pixel_scale(float(np.mean(z[[0, 2]])), capture.calibration.color.fx)
    gx, gy = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    pix = np.stack([gx.ravel(), gy.ravel()], axis=1)
    return ~end_part_masks(pix, joints_xy, scale, SegmentationParams()).any(axis=0).reshape(H, W)


def false_rates(template, cam, capture, truth, tex):
    """§6.3.3 rates of the baked atlas, the camera-UV layer and the plain projection (no retouching).

    Head, hands and feet are left out (:func:`body_region`), as in §6.3.
    """
    H, W = truth.alpha.shape
    K = capture.calibration.color.matrix()
    r = _render_corners(template, cam, K, W, H)
    region = body_region(capture, truth)
    model = r.covered & region
    true_mask = (truth.alpha >= 0.5) & region
    true_bg = ~true_mask.ravel()
    out = {"plain": evaluation.texture_false_rates(model, true_mask)}
    uv = r.interpolate(template.face_uvs.astype(np.float64))[model]
    row, col = _texel_of(uv, tex.size)
    src = tex.source_pixel[row, col]
    bg = np.zeros_like(model)
    bg[model] = (src >= 0) & true_bg[np.maximum(src, 0)]
    out["atlas"] = evaluation.texture_false_rates(model, true_mask, background_on_model_mask=bg)
    cuv = r.interpolate(tex.camera_uv[template.face_vertices].astype(np.float64))[model]
    cxy = uv_to_pixels(cuv, W, H)
    x = np.clip(np.rint(cxy[:, 0]), 0, W - 1).astype(np.int64)
    y = np.clip(np.rint(cxy[:, 1]), 0, H - 1).astype(np.int64)
    bg = np.zeros_like(model)
    bg[model] = true_bg[y * W + x]
    out["camera_uv"] = evaluation.texture_false_rates(model, true_mask, background_on_model_mask=bg)
    return out


def colour_errors(template, capture, truth, tex):
    """Mean absolute colour error of observed texels against the truth at their true surface point."""
    lay = texture.uv_layout(template.face_vertex_counts, template.face_vertices, template.face_uvs,
                            size=tex.size)
    K = rendering_calibration(truth).color.matrix()
    H, W = truth.alpha.shape
    v = truth.vertices_camera
    tris = quads_to_triangles(template.face_vertex_counts, template.face_vertices)
    zbuf = rasterize(project_points(v, K), v[:, 2], tris, width=W, height=H).depth.ravel()
    obs = tex.observed.ravel()[lay.texel]
    interp = lay.interpolation[obs]
    p = np.column_stack([interp @ v[:, k] for k in range(3)])
    xy = project_points(p, K)
    x = np.rint(xy[:, 0]).astype(np.int64)
    y = np.rint(xy[:, 1]).astype(np.int64)
    inside = (x >= 0) & (x < W) & (y >= 0) & (y < H)
    pix = np.where(inside, y * W + x, 0)
    ok = inside & (p[:, 2] <= zbuf[pix] + 0.01) & (truth.alpha.ravel()[pix] >= 1.0)
    got = tex.atlas.reshape(-1, 3)[lay.texel[obs][ok]].astype(np.float64)
    albedo = truth.surface_color.reshape(-1, 3)[pix[ok]].astype(np.float64)
    captured = capture.color.reshape(-1, 3)[pix[ok]].astype(np.float64)
    return {"vs_true_surface": float(np.abs(got - albedo).mean()),
            "vs_capture_at_true_point": float(np.abs(got - captured).mean()),
            "texels_compared_share": float(ok.mean()) if len(ok) else 0.0}


# --------------------------------------------------------------------------------------------------
# pictures

def _picture(template, cam, capture, tex, path):
    H, W = capture.color.shape[:2]
    K = capture.calibration.color.matrix()
    front = _shade_textured(_render_corners(template, cam, K, W, H), template, tex.atlas)
    centre = 0.5 * (cam.min(axis=0) + cam.max(axis=0))
    turn = np.diag([-1.0, 1.0, -1.0])  # half a turn about the camera's vertical (y) axis
    back = _shade_textured(_render_corners(template, (cam - centre) @ turn.T + centre, K, W, H), template, tex.atlas)
    conf = np.zeros(tex.confidence.shape + (3,), np.uint8)
    conf[..., 1] = np.rint(tex.confidence * 255).astype(np.uint8)
    conf[tex.mirrored] = (60, 90, 200)
    conf[tex.filled & ~tex.mirrored] = (200, 60, 60)
    # Crop the three renders to the person and the model, with a margin, so the body is large.
    seen = (front.any(axis=2) | back.any(axis=2))
    ys, xs = np.nonzero(seen)
    x0, x1 = max(0, xs.min() - 20), min(W, xs.max() + 21)
    y0, y1 = max(0, ys.min() - 20), min(H, ys.max() + 21)
    crops = [img[y0:y1, x0:x1] for img in (capture.color, front, back)]
    side = y1 - y0
    atlas_small = cv2.resize(tex.atlas, (side, side), interpolation=cv2.INTER_AREA)
    conf_small = cv2.resize(conf, (side, side), interpolation=cv2.INTER_NEAREST)
    panels = crops + [atlas_small, conf_small]
    row = np.concatenate(panels, axis=1)
    labels = ["capture", "textured model", "from behind", "atlas", "confidence / filled"]
    x = 0
    for img, text in zip(panels, labels):
        cv2.putText(row, text, (x + 4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
        x += img.shape[1]
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(row, cv2.COLOR_RGB2BGR))


# --------------------------------------------------------------------------------------------------
# the section

def run(ctx) -> Section:
    people = participants(ctx)
    out_dir = ctx.out_dir / "texture"
    per_mode = {}
    prep = None
    for mode in MODES:
        results, prep = _results(ctx, mode)
        per_mode[mode] = results
    template = prep.template

    t0 = time.perf_counter()
    texture.uv_layout(template.face_vertex_counts, template.face_vertices, template.face_uvs, size=SIZE,
                      cache=False)
    layout_cold = time.perf_counter() - t0
    # Warm the cache, as a session does once per template: the per-participant times exclude it.
    for side in {SIZE, texture.bake_side(SIZE, people[0][0].color.shape)}:
        texture.uv_layout(template.face_vertex_counts, template.face_vertices, template.face_uvs, size=side)

    rows = {"size": SIZE, "layout_seconds_once_per_template": layout_cold, "participants": []}
    table_rates, table_colour, table_time = [], [], []
    agg = {k: {"fp": [], "fn": []} for k in ("ours", "ours_camera_uv", "ours_full_bake", "ours_no_retouch", "kraevoy",
                                             "kraevoy_no_retouch", "truth", "truth_no_retouch",
                                             "truth_own_silhouette")}
    times = {k: [] for k in ("projection", "retouching", "baking", "total")}
    full_bake_total = []
    colour_rows = []
    shares = {"observed": [], "mirrored": [], "pull_push": []}
    for i, (capture, truth) in enumerate(people):
        entry = {"participant": i + 1}
        for mode in MODES:
            res = per_mode[mode][i]
            if isinstance(res, Exception):
                entry[mode] = {"error": str(res)}
                continue
            # The true-contour run has no silhouette: the given contour is its matte (``contour=``).
            tex = texture.make_texture(template, res.reshape, capture, silhouette=res.silhouette, size=SIZE,
                                       contour=truth.contour if mode == "truth" else None)
            cam = _model_camera(template, res.reshape, capture)
            rates = false_rates(template, cam, capture, truth, tex)
            if mode == "truth":  # as the pipeline calls it today: no matte, the model's own silhouette
                own = texture.make_texture(template, res.reshape, capture, silhouette=None, size=SIZE)
                r_own = false_rates(template, cam, capture, truth, own)["atlas"]
                agg["truth_own_silhouette"]["fp"].append(r_own["false_positive_rate"])
                agg["truth_own_silhouette"]["fn"].append(r_own["false_negative_rate"])
            entry[mode] = {k: {"fp": v["false_positive_rate"], "fn": v["false_negative_rate"]}
                           for k, v in rates.items()}
            key = {"ours": "ours", "kraevoy": "kraevoy", "truth": "truth"}[mode]
            agg[key]["fp"].append(rates["atlas"]["false_positive_rate"])
            agg[key]["fn"].append(rates["atlas"]["false_negative_rate"])
            agg[f"{key}_no_retouch"]["fp"].append(rates["plain"]["false_positive_rate"])
            agg[f"{key}_no_retouch"]["fn"].append(rates["plain"]["false_negative_rate"])
            if mode == "ours":
                agg["ours_camera_uv"]["fp"].append(rates["camera_uv"]["false_positive_rate"])
                agg["ours_camera_uv"]["fn"].append(rates["camera_uv"]["false_negative_rate"])
                # the same bake computed at the full atlas side instead of what the camera resolves
                full = texture.make_texture(template, res.reshape, capture, silhouette=res.silhouette, size=SIZE,
                                            params=texture.TextureParams(bake_size=SIZE))
                r_full = false_rates(template, cam, capture, truth, full)["atlas"]
                agg["ours_full_bake"]["fp"].append(r_full["false_positive_rate"])
                agg["ours_full_bake"]["fn"].append(r_full["false_negative_rate"])
                full_bake_total.append(full.timings["total"])
                for k in times:
                    times[k].append(tex.timings[k])
                ce = colour_errors(template, capture, truth, tex)
                island = tex.observed | tex.filled
                share = {"observed": float(tex.observed.sum() / island.sum()),
                         "mirrored": float(tex.mirrored.sum() / island.sum()),
                         "pull_push": float((tex.filled & ~tex.mirrored).sum() / island.sum())}
                for k in shares:
                    shares[k].append(share[k])
                entry["colour_error"] = ce
                entry["atlas_share"] = share
                entry["timings"] = dict(tex.timings)
                colour_rows.append(ce)
                pic = out_dir / f"participant_{i + 1:02d}.png"
                _picture(template, cam, capture, tex, pic)
                entry["picture"] = str(pic.relative_to(ctx.out_dir))
        rows["participants"].append(entry)

        def pct(mode, which, kind):
            e = entry.get(mode, {})
            return 100 * e[which][kind] if which in e else float("nan")

        table_rates.append([f"#{i + 1}", pct("ours", "atlas", "fp"), pct("ours", "atlas", "fn"),
                            pct("ours", "camera_uv", "fp"), pct("ours", "plain", "fp"),
                            pct("kraevoy", "atlas", "fp"), pct("kraevoy", "atlas", "fn"),
                            pct("kraevoy", "plain", "fp"),
                            pct("truth", "atlas", "fp"), pct("truth", "atlas", "fn"), pct("truth", "plain", "fp")])
        if "colour_error" in entry:
            table_colour.append([f"#{i + 1}", entry["colour_error"]["vs_true_surface"],
                                 entry["colour_error"]["vs_capture_at_true_point"],
                                 100 * entry["atlas_share"]["observed"], 100 * entry["atlas_share"]["mirrored"],
                                 100 * entry["atlas_share"]["pull_push"]])
            table_time.append([f"#{i + 1}"] + [entry["timings"][k] for k in times])

    def mean(xs):
        return float(np.mean(xs)) if xs else float("nan")

    means = {k: {"fp": mean(v["fp"]), "fn": mean(v["fn"]), "total": mean(v["fp"]) + mean(v["fn"])}
             for k, v in agg.items()}
    rows["means"] = means
    rows["colour_error_mean"] = {k: mean([c[k] for c in colour_rows]) for k in
                                 ("vs_true_surface", "vs_capture_at_true_point")}
    rows["atlas_share_mean"] = {k: mean(v) for k, v in shares.items()}
    rows["seconds"] = {k: {"median": float(np.median(v)) if v else float("nan"),
                           "max": float(np.max(v)) if v else float("nan")} for k, v in times.items()}
    rows["full_bake_seconds_median"] = float(np.median(full_bake_total)) if full_bake_total else float("nan")
    rows["goals"] = {"fp": GOAL_FP, "fp_plus_fn": GOAL_TOTAL, "seconds": GOAL_SECONDS}

    table_rates.append(["mean"] + [100 * means["ours"]["fp"], 100 * means["ours"]["fn"],
                                   100 * means["ours_camera_uv"]["fp"], 100 * means["ours_no_retouch"]["fp"],
                                   100 * means["kraevoy"]["fp"], 100 * means["kraevoy"]["fn"],
                                   100 * means["kraevoy_no_retouch"]["fp"],
                                   100 * means["truth"]["fp"], 100 * means["truth"]["fn"],
                                   100 * means["truth_no_retouch"]["fp"]])
    md = [
        f"Atlas {SIZE}², 10 simulated participants. Rates in percent of n_t (pixels inside the true contour), "
        "§6.3.3; how each is counted is in the module docstring of `scripts/benchmarks/texture.py`.\n\n",
        "### Texture false rates (§6.3.3, Tables 6.3–6.4)\n\n",
        md_table(["participant", "ours FP (atlas)", "ours FN", "ours FP (camera-UV layer)",
                  "ours FP without retouching (Fig. 6.8a)", "Kraevoy FP", "Kraevoy FN",
                  "Kraevoy FP without retouching", "true contour FP", "true contour FN",
                  "true contour FP without retouching"], table_rates, floatfmt="{:.3f}"),
        "\n",
        md_table(["", "FP mean", "FN mean", "FP + FN", "goal / dissertation"], [
            ["ours", 100 * means["ours"]["fp"], 100 * means["ours"]["fn"], 100 * means["ours"]["total"],
             f"goal FP ≤ {100 * GOAL_FP:.1f}%: {'met' if means['ours']['fp'] <= GOAL_FP else 'NOT met'}; "
             f"goal FP+FN ≤ {100 * GOAL_TOTAL:.0f}%: {'met' if means['ours']['total'] <= GOAL_TOTAL else 'NOT met'}"
             f"; paper {100 * PAPER['ours'][0]:.2f} / {100 * PAPER['ours'][1]:.2f}"],
            ["ours, camera-UV layer", 100 * means["ours_camera_uv"]["fp"], 100 * means["ours_camera_uv"]["fn"],
             100 * means["ours_camera_uv"]["total"], ""],
            [f"ours baked at the full {SIZE}² (shipped: at the side the camera resolves, then resized)",
             100 * means["ours_full_bake"]["fp"], 100 * means["ours_full_bake"]["fn"],
             100 * means["ours_full_bake"]["total"],
             f"total {np.median(full_bake_total) if full_bake_total else float('nan'):.3f} s median"],
            ["ours without retouching", 100 * means["ours_no_retouch"]["fp"], 100 * means["ours_no_retouch"]["fn"],
             100 * means["ours_no_retouch"]["total"], "Fig. 6.8 (a)"],
            ["Kraevoy", 100 * means["kraevoy"]["fp"], 100 * means["kraevoy"]["fn"], 100 * means["kraevoy"]["total"],
             f"paper {100 * PAPER['kraevoy'][0]:.2f} / {100 * PAPER['kraevoy'][1]:.2f}"],
            ["Kraevoy without retouching", 100 * means["kraevoy_no_retouch"]["fp"],
             100 * means["kraevoy_no_retouch"]["fn"], 100 * means["kraevoy_no_retouch"]["total"], ""],
            ["ours + true contour (matte = the contour)", 100 * means["truth"]["fp"], 100 * means["truth"]["fn"],
             100 * means["truth"]["total"], ""],
            ["ours + true contour, no matte (model's own silhouette, as pipeline.py calls it today)",
             100 * means["truth_own_silhouette"]["fp"], 100 * means["truth_own_silhouette"]["fn"],
             100 * means["truth_own_silhouette"]["total"], ""],
            ["ours + true contour without retouching", 100 * means["truth_no_retouch"]["fp"],
             100 * means["truth_no_retouch"]["fn"], 100 * means["truth_no_retouch"]["total"], ""],
        ], floatfmt="{:.3f}"),
        "\n### Atlas colour and coverage (beyond the dissertation)\n\n",
        "Mean absolute error per channel (0..255) of observed texels: against the true unshaded surface colour "
        "(includes the simulator's Lambert shading, 0.5–1.0, which a projected texture keeps), and against the "
        "captured colour at the texel's true surface point (geometry and registration error only, plus noise). "
        "Shares in percent of the layout's texels.\n\n",
        md_table(["participant", "error vs true surface", "error vs capture at true point", "observed %",
                  "mirrored %", "pull-push %"], table_colour + [[
                      "mean", rows["colour_error_mean"]["vs_true_surface"],
                      rows["colour_error_mean"]["vs_capture_at_true_point"],
                      100 * rows["atlas_share_mean"]["observed"], 100 * rows["atlas_share_mean"]["mirrored"],
                      100 * rows["atlas_share_mean"]["pull_push"]]], floatfmt="{:.2f}"),
        "\n### Time (ours, seconds per participant, UV layout cached)\n\n",
        md_table(["participant", "projection", "retouching", "baking", "total"], table_time + [
            ["median"] + [rows["seconds"][k]["median"] for k in times],
            ["max"] + [rows["seconds"][k]["max"] for k in times]], floatfmt="{:.3f}"),
        f"\nGoal ≤ {GOAL_SECONDS:.0f} s per participant at {SIZE}²: median {rows['seconds']['total']['median']:.3f} s, "
        f"max {rows['seconds']['total']['max']:.3f} s — "
        f"{'met' if rows['seconds']['total']['max'] <= GOAL_SECONDS else 'NOT met by the slowest'}. "
        f"The UV layout is rasterised once per template and size ({layout_cold:.2f} s in this run) and cached.\n",
        "\n### Pictures (ours)\n\n",
        "Capture, the model textured with the baked atlas in the capture camera, the model turned half a turn "
        "(the back is invented: mirrored front colours per body part, pull-push elsewhere), the atlas, and its "
        "confidence map (green = observed, brightness = confidence; blue = mirrored; red = pull-push).\n\n",
    ]
    for e in rows["participants"]:
        if "picture" in e:
            md.append(f"participant #{e['participant']}: ![participant {e['participant']}]({e['picture']})\n\n")
    return Section(name="texture", rows=rows, markdown="".join(md))
