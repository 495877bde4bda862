"""Benchmark sections run by ``scripts/bench.py``.

Each module here is one section, named after the pipeline stage it measures, and
exposes ``run(ctx: BenchContext) -> Section``. Sections measure only; they never
assert, and every figure in ``bench.json``/``bench.md`` is measured in that run.
"""
