"""Tests of the texture stage (humanmodel_addon/core/texture/): projection, retouching, bake."""
import pathlib
import types

import numpy as np
import pytest

from humanmodel_addon.core import texture
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.raster import rasterize

W, H = 64, 48
K = np.array([[60.0, 0.0, 31.5], [0.0, 60.0, 23.5], [0.0, 0.0, 1.0]])
SAMPLE = pathlib.Path(__file__).resolve().parents[2] / "humanmodel_addon" / "data" / "sample_capture"


def _grid(n, x0, x1, y0, y1, z, u0, u1, *, facing=True):
    """An n x n quad grid in the plane z = const of the camera frame with UVs in [u0, u1] x [0, 1].

    Image "up" (smaller y) is v = 1. Counter-clockwise seen from the camera when ``facing``
    (normal toward -z, i.e. toward the camera), clockwise otherwise.
    """
    xs, ys = np.linspace(x0, x1, n + 1), np.linspace(y0, y1, n + 1)
    gx, gy = np.meshgrid(xs, ys)
    verts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)])
    uv = np.column_stack([u0 + (u1 - u0) * (gx.ravel() - x0) / (x1 - x0), 1.0 - (gy.ravel() - y0) / (y1 - y0)])
    faces = []
    for j in range(n):
        for i in range(n):
            a, b, c, d = j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i
            # Camera frame has y down: (a, d, c, b) is counter-clockwise seen from the camera (-z side).
            faces.append([a, d, c, b] if facing else [a, b, c, d])
    faces = np.array(faces)
    return verts, faces, uv[faces.ravel()]


def _mesh(*grids):
    verts, fv, fuv, off = [], [], [], 0
    for v, f, uv in grids:
        verts.append(v)
        fv.append((f + off).ravel())
        fuv.append(uv)
        off += len(v)
    fv = np.concatenate(fv)
    return np.concatenate(verts), np.full(len(fv) // 4, 4), fv, np.concatenate(fuv)


def _front_and_hidden():
    """A plane facing the camera (UV left half) and a larger one hidden right behind it (UV right half)."""
    front = _grid(4, -0.3, 0.3, -0.25, 0.25, 2.0, 0.02, 0.48)
    hidden = _grid(4, -0.25, 0.25, -0.2, 0.2, 2.5, 0.52, 0.98)
    return _mesh(front, hidden)


def test_texture_constant_capture_gives_constant_texture():
    verts, counts, fv, fuv = _front_and_hidden()
    colour = np.array([200, 100, 50], np.uint8)
    img = np.broadcast_to(colour, (H, W, 3)).copy()
    res = texture.bake_texture(verts, counts, fv, fuv, img, K, size=64)
    assert res.observed.any()
    assert np.all(res.atlas[res.observed] == colour)
    # Filled texels and the gutters are the same constant: no dark borders anywhere.
    assert np.all(res.atlas == colour)


def test_texture_hidden_and_back_facing_texels_are_never_observed():
    front = _grid(4, -0.3, 0.3, -0.25, 0.25, 2.0, 0.02, 0.48)
    hidden = _grid(4, -0.25, 0.25, -0.2, 0.2, 2.5, 0.52, 0.98)
    away = _grid(3, 0.35, 0.45, -0.1, 0.1, 2.0, 0.55, 0.95, facing=False)  # beside, facing away
    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    for grids in ((front, hidden), (front, away)):
        verts, counts, fv, fuv = _mesh(*grids)
        res = texture.bake_texture(verts, counts, fv, fuv, img, K, size=64)
        right = np.zeros((64, 64), bool)
        right[:, 32:] = True
        assert res.observed[:, :30].any()
        assert not (res.observed & right).any()
        assert not (res.confidence[right] > 0).any()
        assert res.filled[right].any()
        n_front = len(front[0])
        assert res.visible[:n_front].all() and not res.visible[n_front:].any()


def test_texture_confidence_is_viewing_angle_times_alpha():
    # A plane tilted by 60 degrees about the vertical axis: cos = 0.5 everywhere on it, alpha 1.
    v, f, uv = _grid(6, -0.2, 0.2, -0.2, 0.2, 0.0, 0.05, 0.95)
    c, s = np.cos(np.radians(60)), np.sin(np.radians(60))
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    v = v @ rot.T + [0.0, 0.0, 3.0]
    verts, counts, fv, fuv = _mesh((v, f, uv))
    img = np.full((H, W, 3), 90, np.uint8)
    res = texture.bake_texture(verts, counts, fv, fuv, img, K, size=64, alpha=np.ones((H, W), np.float32))
    conf = res.confidence[res.observed]
    assert len(conf) > 50
    # The view direction varies across the plane by a few degrees around 60.
    assert np.all(np.abs(conf - 0.5) < 0.06)
    assert np.all(res.confidence[~res.observed] == 0)


def test_texture_atlas_row_zero_is_uv_top_and_camera_uv_convention():
    verts, counts, fv, fuv = _mesh(_grid(4, -0.3, 0.3, -0.25, 0.25, 2.0, 0.0, 1.0))
    img = np.zeros((H, W, 3), np.uint8)
    img[: H // 2] = (255, 0, 0)  # top half of the image red, bottom blue
    img[H // 2:] = (0, 0, 255)
    res = texture.bake_texture(verts, counts, fv, fuv, img, K, size=64, alpha=np.ones((H, W), np.float32))
    # The top of the plane in the image has v = 1: the top rows of the atlas.
    assert res.atlas[4, 32, 0] == 255 and res.atlas[4, 32, 2] == 0
    assert res.atlas[59, 32, 2] == 255 and res.atlas[59, 32, 0] == 0
    x = K[0, 0] * verts[:, 0] / verts[:, 2] + K[0, 2]
    y = K[1, 1] * verts[:, 1] / verts[:, 2] + K[1, 2]
    np.testing.assert_allclose(res.camera_uv[:, 0], (x + 0.5) / W, atol=1e-6)
    np.testing.assert_allclose(res.camera_uv[:, 1], 1.0 - (y + 0.5) / H, atol=1e-6)
    assert res.camera_uv.dtype == np.float32 and res.atlas.shape == (64, 64, 3) and res.atlas.dtype == np.uint8


def test_texture_retouching_keeps_samples_inside_the_matte():
    # The model is larger than the person: its outer ring projects onto background.
    verts, counts, fv, fuv = _mesh(_grid(8, -0.4, 0.4, -0.3, 0.3, 2.0, 0.0, 1.0))
    yy, xx = np.mgrid[0:H, 0:W]
    person = (np.abs(xx - 31.5) < 8) & (np.abs(yy - 23.5) < 6)
    img = np.where(person[..., None], np.uint8([30, 160, 90]), np.uint8([250, 250, 250])).astype(np.uint8)
    alpha = person.astype(np.float32)
    res = texture.bake_texture(verts, counts, fv, fuv, img, K, size=64, alpha=alpha)
    src = res.source_pixel[res.source_pixel >= 0]
    assert len(src) and person.ravel()[src].all()
    assert np.all(res.atlas == [30, 160, 90])  # nothing white anywhere, filled texels and gutters included
    u, v = res.camera_uv[:, 0] * W - 0.5, (1.0 - res.camera_uv[:, 1]) * H - 0.5
    assert person[np.rint(v).astype(int), np.rint(u).astype(int)].all()
    # Without retouching the outer vertices keep their projection on the background.
    raw = texture.bake_texture(verts, counts, fv, fuv, img, K, size=64, alpha=alpha,
                               params=texture.TextureParams(retouch=False))
    u, v = raw.camera_uv[:, 0] * W - 0.5, (1.0 - raw.camera_uv[:, 1]) * H - 0.5
    assert not person[np.clip(np.rint(v).astype(int), 0, H - 1), np.clip(np.rint(u).astype(int), 0, W - 1)].all()
    # Observed texels are those inside the person; the outer ring is filled, not observed.
    assert res.filled.any() and res.observed.any()


def test_texture_mirror_fill_takes_the_front_of_the_same_part():
    # Two stacked planes = one "part" seen from the front through its back (a slab): the back plane's
    # texels take the front colours at their projection; a second part behind gets no mirror.
    front = _grid(4, -0.3, 0.3, -0.25, 0.25, 2.0, 0.02, 0.48)
    back = _grid(4, -0.3, 0.3, -0.25, 0.25, 2.1, 0.52, 0.98, facing=False)
    verts, counts, fv, fuv = _mesh(front, back)
    rng = np.random.default_rng(2)
    img = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    same = np.zeros(len(verts), np.int16)
    res = texture.bake_texture(verts, counts, fv, fuv, img, K, size=64, parts=same, part_names=("torso",))
    right = np.zeros((64, 64), bool)
    right[:, 34:62] = True
    assert (res.mirrored & right).sum() > 0.5 * (res.filled & right).sum()
    assert not (res.mirrored & ~res.filled).any()
    other = same.copy()
    other[len(front[0]):] = 1
    res2 = texture.bake_texture(verts, counts, fv, fuv, img, K, size=64, parts=other,
                                part_names=("torso", "head"))
    assert not (res2.mirrored & right).any()


def test_texture_pull_push_keeps_known_and_fills_smoothly():
    rng = np.random.default_rng(7)
    col = rng.uniform(0, 255, (32, 32, 3)).astype(np.float32)
    known = rng.random((32, 32)) < 0.1
    out = texture.pull_push(col, known)
    np.testing.assert_array_equal(out[known], col[known])
    assert out.min() >= col[known].min() - 1e-3 and out.max() <= col[known].max() + 1e-3
    one = np.zeros((32, 32), bool)
    one[5, 9] = True
    out1 = texture.pull_push(col, one)
    np.testing.assert_allclose(out1, np.broadcast_to(col[5, 9], out1.shape), atol=1e-3)


def test_texture_uv_layout_covers_each_texel_once_with_valid_barycentrics():
    verts, counts, fv, fuv = _front_and_hidden()
    lay = texture.uv_layout(counts, fv, fuv, size=64, cache=False)
    assert lay.island.sum() == len(lay.texel) == len(np.unique(lay.texel))
    np.testing.assert_allclose(lay.barycentric.sum(axis=1), 1.0, atol=1e-5)
    assert lay.barycentric.min() >= -1e-6
    # The texel centre reproduced from its barycentrics and the corner UVs.
    uv_px = np.column_stack([fuv[:, 0] * 64 - 0.5, (1 - fuv[:, 1]) * 64 - 0.5])
    from humanmodel_addon.core.raster import quads_to_triangles
    corners = quads_to_triangles(counts, np.arange(len(fv)))[lay.triangle]
    centre = np.einsum("nk,nkc->nc", lay.barycentric, uv_px[corners])
    np.testing.assert_allclose(centre, np.column_stack([lay.texel % 64, lay.texel // 64]), atol=1e-3)
    np.testing.assert_array_equal(lay.texel_vertices, fv[corners])


def test_texture_rejects_bad_input():
    verts, counts, fv, fuv = _front_and_hidden()
    img = np.zeros((H, W, 3), np.uint8)
    with pytest.raises(HumanModelError):
        texture.bake_texture(verts * [1, 1, -1], counts, fv, fuv, img, K, size=64)
    with pytest.raises(HumanModelError):
        texture.bake_texture(verts, counts, fv, fuv, img.astype(np.float32), K, size=64)
    with pytest.raises(HumanModelError):
        texture.bake_texture(verts, counts, fv, fuv, img, K, size=4)
    with pytest.raises(HumanModelError):
        texture.TextureParams(no_mirror_parts=("tail",))


@pytest.fixture(scope="module")
def sample():
    from humanmodel_addon.core.simulator import load_participant
    from humanmodel_addon.core.template import load_template

    capture, truth = load_participant(SAMPLE)
    return capture, truth, load_template()


def _true_matrix(truth):
    c = truth.participant["calibration_true"]["color"]
    return np.array([[c["fx"], 0, c["cx"]], [0, c["fy"], c["cy"]], [0, 0, 1.0]])


def test_texture_simulator_no_texel_takes_background(sample):
    capture, truth, tpl = sample
    # A model 4% too large about its centre: its rim covers background in the true camera.
    v = truth.vertices_camera
    c = v.mean(axis=0)
    model = c + 1.04 * (v - c)
    parts, names = texture.vertex_parts(tpl)
    matte = types.SimpleNamespace(alpha=truth.alpha, mask=truth.alpha >= 0.5)
    res = texture.bake_texture(model, tpl.face_vertex_counts, tpl.face_vertices, tpl.face_uvs, capture.color,
                               _true_matrix(truth), alpha=matte.alpha, mask=matte.mask, parts=parts,
                               part_names=names, size=256)
    src = res.source_pixel[res.source_pixel >= 0]
    assert len(src) > 1000
    assert (truth.alpha.ravel()[src] >= 0.5).all()
    # Without retouching the same model shows background at its rim (the per-vertex projection).
    raw = texture.bake_texture(model, tpl.face_vertex_counts, tpl.face_vertices, tpl.face_uvs, capture.color,
                               _true_matrix(truth), alpha=matte.alpha, mask=matte.mask, parts=parts,
                               part_names=names, size=256, params=texture.TextureParams(retouch=False))
    H_, W_ = truth.alpha.shape

    def bg_vertices(r):
        x = np.clip(np.rint(r.camera_uv[:, 0] * W_ - 0.5).astype(int), 0, W_ - 1)
        y = np.clip(np.rint((1 - r.camera_uv[:, 1]) * H_ - 0.5).astype(int), 0, H_ - 1)
        return int((r.visible & (truth.alpha[y, x] < 0.5)).sum())

    assert bg_vertices(raw) > 20 and bg_vertices(res) == 0
    # Observed texels are a subset of the layout; observed and filled partition it.
    assert not (res.observed & res.filled).any()
    assert 0.1 < res.observed.sum() / (res.observed | res.filled).sum() < 0.7


def test_texture_simulator_true_model_colours_match_the_capture(sample):
    capture, truth, tpl = sample
    res = texture.bake_texture(truth.vertices_camera, tpl.face_vertex_counts, tpl.face_vertices, tpl.face_uvs,
                               capture.color, _true_matrix(truth), alpha=truth.alpha, size=256)
    # Render the textured true model: every fully covered person pixel whose texel was observed shows
    # (up to resampling) the captured colour there.
    from humanmodel_addon.core.raster import quads_to_triangles
    corners = quads_to_triangles(tpl.face_vertex_counts, np.arange(len(tpl.face_vertices)))
    v = truth.vertices_camera
    Km = _true_matrix(truth)
    xy = v[:, :2] / v[:, 2:3] * [Km[0, 0], Km[1, 1]] + Km[:2, 2]
    fvx = tpl.face_vertices
    r = rasterize(xy[fvx], v[fvx, 2], corners, width=640, height=480)
    hit = r.covered & (truth.alpha >= 1.0)
    uv = r.interpolate(tpl.face_uvs.astype(np.float64))[hit]
    col = np.clip(np.rint(uv[:, 0] * 256 - 0.5), 0, 255).astype(int)
    row = np.clip(np.rint((1 - uv[:, 1]) * 256 - 0.5), 0, 255).astype(int)
    seen = res.observed[row, col]
    diff = np.abs(res.atlas[row, col].astype(float) - capture.color[hit].astype(float))[seen]
    assert seen.mean() > 0.8
    assert np.median(diff) < 12


def test_texture_uv_layout_cached_on_disk_loads_equal_and_survives_a_bad_file(tmp_path, monkeypatch):
    from humanmodel_addon.core.texture import layout as layout_mod

    verts, counts, fv, fuv = _front_and_hidden()
    made = texture.uv_layout(counts, fv, fuv, size=64, cache=False, cache_dir=tmp_path)
    (path,) = tmp_path.glob("uv-layout-*.npz")
    assert not list(tmp_path.glob(".*.tmp")), "no temporary file is left behind"
    rasterised, real_rasterize = [], layout_mod.rasterize

    def counting_rasterize(*args, **kwargs):
        rasterised.append(1)
        return real_rasterize(*args, **kwargs)

    monkeypatch.setattr(layout_mod, "rasterize", counting_rasterize)
    loaded = texture.uv_layout(counts, fv, fuv, size=64, cache=False, cache_dir=tmp_path)
    assert not rasterised, "a cached layout is loaded, not rasterised again"
    for name in ("texel", "texel_vertices", "barycentric", "triangle", "island", "island_labels", "owner",
                 "owner_boxes"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(made, name), err_msg=name)
    assert (loaded.interpolation != made.interpolation).nnz == 0
    path.write_bytes(b"not a zip file")
    rebuilt = texture.uv_layout(counts, fv, fuv, size=64, cache=False, cache_dir=tmp_path)
    assert rasterised and np.array_equal(rebuilt.texel, made.texel)
    assert path.stat().st_size > 100, "the unreadable cache file was rewritten"


def test_texture_make_texture_on_a_pipeline_result(sample, tmp_path_factory):
    from humanmodel_addon.core import pipeline

    capture, truth, tpl = sample
    params = pipeline.PipelineParams(texture_size=128)
    cache = tmp_path_factory.mktemp("encodings")
    prep = pipeline.prepare_template(cache_dir=cache, params=params)
    assert len(list(cache.glob("uv-layout-*.npz"))) == 1, "the template's UV layout is made when it is prepared"
    out = pipeline.run(capture, prep, params=params)
    tex = out.texture
    assert isinstance(tex, texture.TextureResult)
    assert tex.camera_uv.shape == (tpl.n_vertices, 2) and tex.visible.shape == (tpl.n_vertices,)
    assert tex.atlas.shape == (128, 128, 3) and tex.confidence.shape == (128, 128)
    assert np.all((tex.camera_uv >= 0) & (tex.camera_uv <= 1))
    assert 0.3 < tex.visible.mean() < 0.8
    assert set(tex.timings) >= {"projection", "retouching", "baking", "total"}


def test_texture_fill_stays_inside_each_uv_island():
    # Two planes side by side in the image (left red, right blue), each its own UV island; the lower
    # half of each is hidden behind a third plane (another part, so no mirror): its texels are filled
    # from their own island only, and each island's gutter share repeats its own colour.
    left = _grid(4, -0.3, -0.02, -0.25, 0.25, 2.0, 0.02, 0.40)
    right = _grid(4, 0.02, 0.3, -0.25, 0.25, 2.0, 0.60, 0.98)
    cover = _grid(2, -0.2, 0.2, 0.0, 0.13, 1.5, 0.45, 0.55)
    verts, counts, fv, fuv = _mesh(left, right, cover)
    img = np.zeros((H, W, 3), np.uint8)
    img[:, : W // 2] = (255, 0, 0)
    img[:, W // 2:] = (0, 0, 255)
    parts = np.zeros(len(verts), np.int16)
    parts[-len(cover[0]):] = 1
    res = texture.bake_texture(verts, counts, fv, fuv, img, K, size=64, parts=parts, part_names=("torso", "head"),
                               alpha=np.ones((H, W), np.float32))
    lay = texture.uv_layout(counts, fv, fuv, size=64)
    assert res.filled[:, :27].any() and res.filled[:, 38:].any()
    for cols, colour in ((slice(0, 27), (255, 0, 0)), (slice(38, 64), (0, 0, 255))):
        own = np.zeros((64, 64), bool)
        own[:, cols] = True
        assert np.all(res.atlas[own & (lay.owner == lay.owner[32, cols.start + 5])] == colour)


def test_texture_contour_matte_fills_the_outline():
    square = np.array([[10.0, 10.0], [30.0, 10.0], [30.0, 20.0], [10.0, 20.0]])
    m = texture.contour_matte(square, 40, 30)
    assert m.dtype == np.float32 and m.shape == (30, 40)
    assert m[15, 20] == 1 and m[5, 5] == 0 and m[15, 35] == 0
    assert abs(m.sum() - 21 * 11) <= 21 + 11  # area of the square, up to its boundary pixels


def test_texture_baked_at_what_the_camera_resolves_then_shown_at_the_asked_size():
    import cv2
    verts, counts, fv, fuv = _front_and_hidden()
    rng = np.random.default_rng(3)
    img = cv2.GaussianBlur(rng.integers(0, 256, (H, W, 3), dtype=np.uint8), (0, 0), 3)
    full = texture.bake_texture(verts, counts, fv, fuv, img, K, size=128,
                                params=texture.TextureParams(bake_size=128))
    half = texture.bake_texture(verts, counts, fv, fuv, img, K, size=128, params=texture.TextureParams(bake_size=64))
    for name in ("atlas", "observed", "filled", "mirrored", "confidence", "source_pixel"):
        assert getattr(half, name).shape[:2] == (128, 128), name
    assert (half.observed == full.observed).mean() > 0.95
    both = half.observed & full.observed
    assert np.abs(half.atlas[both].astype(int) - full.atlas[both].astype(int)).mean() < 6
    assert not (half.observed & half.filled).any() and not (half.filled & ~(half.filled | half.observed)).any()
    assert texture.bake_side(2048, (480, 640)) == 1024 and texture.bake_side(2048, (960, 1280)) == 2048
    assert texture.bake_side(2048, (415, 739)) == 1024
    assert texture.bake_side(512, (480, 640)) == 512
    assert texture.bake_side(2048, (480, 640), texture.TextureParams(bake_size=256)) == 256


def test_texture_maps_at_the_asked_size_are_the_bakes_maps_made_when_read():
    verts, counts, fv, fuv = _front_and_hidden()
    rng = np.random.default_rng(4)
    img = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    res = texture.bake_texture(verts, counts, fv, fuv, img, K, size=128, params=texture.TextureParams(bake_size=64))
    baked = res.baked
    assert baked.observed.shape == (64, 64) and res.atlas.shape == (128, 128, 3)
    assert "observed" not in vars(res)  # nothing at the asked size until it is read

    def up(a):
        return np.repeat(np.repeat(a, 2, axis=0), 2, axis=1)

    for name in ("confidence", "observed", "mirrored", "source_pixel"):
        assert np.array_equal(getattr(res, name), up(getattr(baked, name))), name
        assert getattr(res, name).dtype == getattr(baked, name).dtype
    assert np.array_equal(res.filled, up(baked.island & ~baked.observed))
    assert res.observed is res.observed  # made once
    same = texture.bake_texture(verts, counts, fv, fuv, img, K, size=64, params=texture.TextureParams(bake_size=64))
    assert same.observed is same.baked.observed and np.array_equal(same.filled, same.baked.island & ~same.baked.observed)


def test_texture_atlas_png_is_the_atlas_encoded_once():
    import cv2

    verts, counts, fv, fuv = _front_and_hidden()
    img = np.random.default_rng(5).integers(0, 256, (H, W, 3), dtype=np.uint8)
    res = texture.bake_texture(verts, counts, fv, fuv, img, K, size=64)
    png = res.atlas_png
    assert res.atlas_png is png
    back = cv2.cvtColor(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert np.array_equal(back, res.atlas)
