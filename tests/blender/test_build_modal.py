"""The modal Build as a window would drive it: the stages run on a worker, timer ticks only poll it.

Headless Blender has no window to add a timer to, so the test calls the
operator's own ``modal`` with timer and Esc events, as the window manager would.
"""
import time
import types

import bpy
import pytest

from humanmodel_addon.blender import operators, runtime, template_io
from humanmodel_addon.blender.progress import ProgressReporter
from humanmodel_addon.core.threaded_run import ThreadedRun

OP = operators.HUMANMODEL_OT_build


def _modal_build(context):
    """An object standing in for the running operator, started as ``invoke`` starts it."""
    reports = []
    op = types.SimpleNamespace(_timer=None, _gen=None, _run=None, _progress=None, _template=None, _warnings=[],
                               report=lambda kind, msg: reports.append((set(kind), msg)))
    for name in ("_finish", "_complete", "modal"):
        setattr(op, name, types.MethodType(getattr(OP, name), op))
    assert OP._start(op, context) == ""
    gen, capture, op._gen = op._gen, runtime.state(context.scene).capture, None
    op._progress = ProgressReporter(context)
    op._run = ThreadedRun(lambda: operators._with_stage_images(gen, capture), name="HumanModel build")
    return op, reports


def _event(kind):
    return types.SimpleNamespace(type=kind)


@pytest.fixture
def loaded(template_objects):
    scene = bpy.context.scene
    scene.humanmodel.params.texture_size = 256
    assert bpy.ops.humanmodel.load_sample() == {"FINISHED"}
    return template_objects


def test_timer_ticks_poll_the_worker_until_the_result_is_stored(loaded):
    context = bpy.context
    op, reports = _modal_build(context)
    longest, status = 0.0, {"RUNNING_MODAL"}
    deadline = time.perf_counter() + 600
    while status == {"RUNNING_MODAL"} and time.perf_counter() < deadline:
        t0 = time.perf_counter()
        status = op.modal(context, _event("TIMER"))
        longest = max(longest, time.perf_counter() - t0)
        time.sleep(0.02)
    assert status == {"FINISHED"}, reports
    st = runtime.state(context.scene)
    assert st.result is not None and set(st.result.timings) >= {"prepare", "silhouette", "decoding", "rig"}
    assert not st.running and op._run is None
    print(f"longest timer tick while building: {longest:.3f} s")  # the bench measures it; not asserted here


def test_esc_cancels_at_once_and_changes_nothing(loaded):
    context = bpy.context
    body, rig = loaded
    digest = template_io.content_digest(body, rig)
    op, reports = _modal_build(context)
    run = op._run
    assert op.modal(context, _event("MOUSEMOVE")) == {"PASS_THROUGH"}
    assert op.modal(context, _event("ESC")) == {"CANCELLED"}
    assert any("cancelled" in msg for _, msg in reports)
    assert run.finished is not None and run.finished.kind == "cancelled"
    assert run.join(600), "the worker ends at its next stage boundary"
    st = runtime.state(context.scene)
    assert st.result is None and not st.running
    assert template_io.content_digest(body, rig) == digest


def test_the_shipped_templates_cache_is_made_off_the_main_thread_and_a_build_waits_for_it(monkeypatch, tmp_path):
    import threading

    from humanmodel_addon.blender import template_cache
    from humanmodel_addon.core import pipeline

    seen, release = [], threading.Event()

    def fake_prepare(*, cache_dir):
        seen.append((threading.current_thread().name, cache_dir))
        release.wait(30)
        raise OSError("disk full")  # a failed warm-up is logged, never raised

    monkeypatch.setattr(pipeline, "prepare_template", fake_prepare)
    thread = template_cache.warm_up(tmp_path)
    assert thread.daemon and thread is not threading.current_thread()
    release.set()
    template_cache.wait(30)
    assert not thread.is_alive()
    assert seen == [("HumanModel template cache", tmp_path)]
