"""One BLAS thread while the pipeline runs, the previous count back afterwards."""
import sys

import numpy as np  # noqa: F401  (loads numpy's OpenBLAS)
import scipy.linalg  # noqa: F401  (and scipy's)

from humanmodel_addon.core import blas_threads


def test_loaded_openblas_paths_reads_the_mapped_libraries():
    maps = ("7f0 r-xp 0 08:01 12 /x/numpy.libs/libscipy_openblas64_-4b78.so\n"
            "7f1 r--p 0 08:01 12 /x/numpy.libs/libscipy_openblas64_-4b78.so\n"
            "7f2 r-xp 0 08:01 13 /usr/lib/libc.so.6\n"
            "7f3 rw-p 0 00:00 0 \n")
    assert blas_threads.loaded_openblas_paths(maps) == ["/x/numpy.libs/libscipy_openblas64_-4b78.so"]


def test_one_thread_inside_and_the_counts_back_after_also_when_nested():
    controls = blas_threads._controls()
    if sys.platform.startswith("linux"):
        assert len(controls) >= 2  # numpy's and scipy's OpenBLAS, as their Linux wheels ship them
    before = [get() for _, get in controls]
    with blas_threads.one_blas_thread():
        assert all(get() == 1 for _, get in controls)
        with blas_threads.one_blas_thread():  # a second user (a batch capture beside a Build)
            pass
        assert all(get() == 1 for _, get in controls)  # still one until the last one leaves
    assert [get() for _, get in controls] == before


def test_the_counts_come_back_when_the_block_raises():
    controls = blas_threads._controls()
    before = [get() for _, get in controls]
    try:
        with blas_threads.one_blas_thread():
            raise ValueError("a stage failed")
    except ValueError:
        pass
    assert [get() for _, get in controls] == before
