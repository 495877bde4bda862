"""Run the benchmark sections and write ``bench.json`` and ``bench.md``.

Usage: ``python scripts/bench.py --out out/bench [--only corners,mean_value] [--population tuning]``.
Every section measures the evaluation population (``benchmarks/common.py``); ``--population tuning``
measures the population thresholds and defaults are chosen on instead.
Sections are the modules of ``scripts/benchmarks`` listed in ``SECTIONS``.
"""
from __future__ import annotations

import argparse
import datetime
import importlib
import json
import pathlib
import sys
import time
import traceback

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "scripts"))

from benchmarks.common import BenchContext, machine_description, population_note  # noqa: E402

#: Pipeline order; each name is a module in scripts/benchmarks/.
SECTIONS = [
    "capture",
    "silhouette",
    "person_mask",
    "corners",
    "segmentation",
    "mean_value",
    "reshaping",
    "measurements",
    "texture",
    "rig",
    "skeleton",
    "rigs",
    "reliability",
    "end_to_end",
    "scale",
    "refusals",
]


def summary_figures(sections: dict, prefix: str = "", depth: int = 0) -> dict:
    """The summary-level numbers of bench.json sections: ``"section > key > ..." -> float``.

    Per-participant lists, per-joint / per-bone tables and parameters are left out.
    """
    out = {}
    for key, value in sections.items():
        path = f"{prefix} > {key}" if prefix else str(key)
        if isinstance(value, bool):
            continue
        if isinstance(value, (int, float)):
            out[path] = float(value)
        elif isinstance(value, dict) and depth < 3 and not str(key).startswith(("per_", "params")):
            out.update(summary_figures(value, path, depth + 1))
    return out


def compare_with(baseline: dict, report: dict, name: str) -> str:
    """A bench.md section: the figures of ``baseline`` and of this run that both have, side by side."""
    old = summary_figures(baseline.get("sections", {}))
    new = summary_figures(report["sections"])
    keys = [k for k in new if k in old and not k.endswith("seconds")]
    rows = [f"| {k} | {old[k]:.4g} | {new[k]:.4g} |" for k in keys]
    only_new = [k for k in new if k not in old and not k.endswith("seconds")]
    pop = baseline.get("population")
    pop_name = pop.get("name", "?") if isinstance(pop, dict) else "seed 1, the simulator before issue 16"
    return ("\n## Compared with an earlier run\n\n"
            f"Baseline: `{name}` ({baseline.get('date', '?')}; population: {pop_name}). "
            "Same key, old and new population or code; timings left out.\n\n"
            "| figure | baseline | this run |\n|---|---|---|\n" + "\n".join(rows) + "\n"
            + (f"\nNew in this run (no baseline figure): {', '.join(only_new)}\n" if only_new else ""))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=REPO / "out" / "bench")
    parser.add_argument("--only", default="", help="comma-separated section names")
    parser.add_argument("--population", choices=("evaluation", "tuning"), default="evaluation",
                        help="evaluation (reported) or tuning (to choose thresholds on)")
    parser.add_argument("--baseline", type=pathlib.Path, default=None,
                        help="an earlier bench.json: bench.md ends with its figures beside this run's")
    args = parser.parse_args(argv)
    wanted = [s for s in args.only.split(",") if s] or SECTIONS
    unknown = sorted(set(wanted) - set(SECTIONS))
    if unknown:
        parser.error(f"unknown section(s) {unknown}; expected some of {SECTIONS}")
    args.out.mkdir(parents=True, exist_ok=True)
    ctx = BenchContext(out_dir=args.out, repo_root=REPO, population=args.population)

    report: dict = {"machine": machine_description(),
                    "date": datetime.datetime.now().isoformat(timespec="seconds"),
                    "sections": {}}
    report["population"] = {"name": args.population, "note": population_note(args.population)}
    md = [f"# HumanModel benchmark\n\n{report['date']} on {report['machine']}\n\n"
          f"{report['population']['note']}\n"]
    failed = False
    for name in wanted:
        print(f"[bench] {name} ...", flush=True)
        t0 = time.perf_counter()
        try:
            section = importlib.import_module(f"benchmarks.{name}").run(ctx)
        except Exception:  # a broken section is reported, the others still run
            failed = True
            tb = traceback.format_exc()
            print(tb, file=sys.stderr)
            report["sections"][name] = {"error": tb.splitlines()[-1]}
            md.append(f"\n## {name}\n\nFAILED: `{tb.splitlines()[-1]}`\n")
            continue
        section.rows["section_seconds"] = time.perf_counter() - t0
        report["sections"][section.name] = section.rows
        md.append(f"\n## {section.name}\n\n{section.markdown}")
        print(f"[bench] {name} done in {section.rows['section_seconds']:.1f} s", flush=True)

    if args.baseline is not None:
        md.append(compare_with(json.loads(args.baseline.read_text()), report, str(args.baseline)))
    (args.out / "bench.json").write_text(json.dumps(report, indent=2, default=float))
    (args.out / "bench.md").write_text("".join(md))
    print(f"[bench] wrote {args.out / 'bench.json'} and {args.out / 'bench.md'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
