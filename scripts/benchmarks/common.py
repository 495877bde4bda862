"""Shared plumbing for benchmark sections: the context and the section result."""
from __future__ import annotations

import dataclasses
import functools
import pathlib
import time
from typing import Any, Callable

#: Seed and size of the fixed benchmark population of simulated participants: the EVALUATION population
#: (``simulate.py --preset evaluation --seed 16``), which no threshold or default was chosen on.
PARTICIPANT_SEED = 16
PARTICIPANT_COUNT = 10
#: The seed of the TUNING population (``simulate.py --seed 1``, the default generator): the one the
#: pipeline's thresholds and defaults were chosen on, and the population of the benchmarks before issue 16.
TUNING_SEED = 1
#: Population name -> (seed, ``simulate.py`` preset).
POPULATIONS = {"evaluation": (PARTICIPANT_SEED, "evaluation"), "tuning": (TUNING_SEED, "tuning")}
#: What bench.md says about the two.
POPULATION_NOTE = (
    f"Evaluation population: {PARTICIPANT_COUNT} participants, seed {PARTICIPANT_SEED}, generator "
    "`simulator.evaluation_params()` (`scripts/simulate.py --preset evaluation --seed "
    f"{PARTICIPANT_SEED}`): camera-like edges (1.5 px Blackman-Harris pixel filter), varying light, skin- and "
    "clothing-coloured background behind the hands and arms, more photographs, Kinect v1 / v2 / Azure depth as "
    "the sensors make it, a misregistration per participant, statures 1.40-2.30 m spread evenly over both sexes, "
    "measurement targets and local offsets, heads not to the body's scale, 3 of 10 without face tracking, "
    f"cooperative poses (arms 20-60° from the body, elbows bent 0-50°). Tuning population (thresholds and defaults were chosen on it; not reported here): seed "
    f"{TUNING_SEED}, the default generator `SimulatorParams()` (`scripts/simulate.py --seed {TUNING_SEED}`).")


@dataclasses.dataclass
class Section:
    """One benchmark section.

    Attributes
    ----------
    name : str
        Section key in ``bench.json`` (the stage's name).
    rows : dict
        JSON-serialisable measured figures.
    markdown : str
        Human-readable tables for ``bench.md``.
    """

    name: str
    rows: dict[str, Any]
    markdown: str


@dataclasses.dataclass
class BenchContext:
    """What sections share: the output folder and lazily built inputs.

    ``participants()`` returns the fixed population of simulated captures once
    the simulator exists; sections that need it call it and it is built once.
    """

    out_dir: pathlib.Path
    repo_root: pathlib.Path
    #: "evaluation" (what the bench reports) or "tuning" (``bench.py --population tuning``: to choose
    #: thresholds and defaults on, never to report).
    population: str = "evaluation"
    _cache: dict[str, Any] = dataclasses.field(default_factory=dict)

    def cached(self, key: str, build: Callable[[], Any]) -> Any:
        """Build a shared input once per run (e.g. the participants)."""
        if key not in self._cache:
            self._cache[key] = build()
        return self._cache[key]


def timed(fn: Callable[..., Any], *args: Any, repeat: int = 1, **kwargs: Any) -> tuple[Any, float]:
    """Call ``fn`` ``repeat`` times; return the last result and the median seconds."""
    times = []
    result = None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        result = fn(*args, **kwargs)
        times.append(time.perf_counter() - t0)
    times.sort()
    return result, times[len(times) // 2]


def md_table(header: list[str], rows: list[list[Any]], floatfmt: str = "{:.4g}") -> str:
    """Render a markdown table; floats are formatted with ``floatfmt``."""
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return floatfmt.format(v)
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


@functools.lru_cache(maxsize=1)
def machine_description() -> str:
    """A one-line description of this machine for the report header."""
    import os
    import platform

    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def population_note(population: str) -> str:
    """What bench.md says about the population a run measured."""
    if population == "tuning":
        return ("**Tuning population** (`bench.py --population tuning`): seed "
                f"{TUNING_SEED}, the default generator `SimulatorParams()`. Thresholds and defaults are chosen on it; "
                "figures measured on it are not the bench's results (those are on the evaluation population, "
                f"seed {PARTICIPANT_SEED}).")
    return POPULATION_NOTE
