"""The huge-page hint: turned off only where the kernel stalls on it, never against the user's setting."""
import numpy as np
import pytest

from humanmodel_addon.core import memory


@pytest.fixture
def restore_hint():
    before = memory.numpy_hugepage_hint()
    yield
    memory.set_numpy_hugepage_hint(before)


@pytest.mark.parametrize("text, chosen, stalls", [
    ("always defer defer+madvise [madvise] never\n", "madvise", True),
    ("[always] defer defer+madvise madvise never\n", "always", True),
    ("always defer [defer+madvise] madvise never\n", "defer+madvise", True),
    ("always [defer] defer+madvise madvise never\n", "defer", False),
    ("always defer defer+madvise madvise [never]\n", "never", False),
])
def test_the_bracketed_defrag_setting_decides(tmp_path, text, chosen, stalls):
    path = tmp_path / "defrag"
    path.write_text(text)
    assert memory.selected_setting(text) == chosen
    assert memory.hugepage_hint_stalls(path) is stalls


def test_an_unreadable_setting_is_no_stall(tmp_path):
    assert memory.hugepage_hint_stalls(tmp_path / "missing") is False


def test_the_hint_is_turned_off_where_it_stalls_and_results_do_not_change(tmp_path, restore_hint):
    path = tmp_path / "defrag"
    path.write_text("always defer defer+madvise [madvise] never\n")
    rng = np.random.default_rng(3)
    a = rng.normal(size=(1024, 1024))           # 8 MB: an array numpy would mark
    before = np.cumsum(a)
    memory.set_numpy_hugepage_hint(True)
    assert memory.avoid_hugepage_stalls(environ={}, defrag_path=path) is (memory.sys.platform.startswith("linux"))
    if memory.sys.platform.startswith("linux"):
        assert memory.numpy_hugepage_hint() is False
    assert np.array_equal(np.cumsum(a), before)


def test_the_users_setting_and_a_kernel_that_does_not_stall_keep_the_hint(tmp_path, restore_hint):
    path = tmp_path / "defrag"
    path.write_text("always [defer] defer+madvise madvise never\n")
    memory.set_numpy_hugepage_hint(True)
    assert memory.avoid_hugepage_stalls(environ={}, defrag_path=path) is False
    path.write_text("always defer defer+madvise [madvise] never\n")
    assert memory.avoid_hugepage_stalls(environ={"NUMPY_MADVISE_HUGEPAGE": "1"}, defrag_path=path) is False
    assert memory.numpy_hugepage_hint() is True
