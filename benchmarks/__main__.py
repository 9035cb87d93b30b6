"""``python -m benchmarks [--quick] [--parts ...] [--out DIR]``: run the suite, write the
figures (CSV, results.json) and report.md with its plots.

The full run writes ``benchmarks/results/`` (committed: the report of a real run, with
the machine's state in it); ``--quick`` (the smoke run of ``make test``) writes
``benchmarks/results/quick/`` (ignored by git). Exit status 1 when a part raised or an
accuracy check failed (an error against an independent reference above what the
solver promises, a backward error above the accepted one, a mode missing); times are
never checked.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
import traceback
from pathlib import Path

from . import harness, report

PARTS = ["peers", "shortcuts", "pareto", "scaling", "scale", "legacy"]
QUICK_PARTS = ["peers", "shortcuts", "pareto", "scaling", "scale"]


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    ap.add_argument("--quick", action="store_true", help="the smoke run (N = 14, small "
                    "scaling points; under 3 minutes)")
    ap.add_argument("--parts", nargs="+", choices=PARTS, help="run only these parts")
    ap.add_argument("--out", type=Path, help="output directory (default benchmarks/results "
                    "or benchmarks/results/quick)")
    ap.add_argument("--scale-grains", type=int, help="grains of the scale part's pipeline "
                    "(default 100000; quick: 300)")
    ap.add_argument("--scaling-max", type=int, help="largest packing (grains) of the scaling "
                    "part (default: every size of its table)")
    ap.add_argument("--scaling-cap", action="append", default=[], metavar="TASK=GRAINS",
                    help="largest packing of one scaling task (repeatable), e.g. trace=3000")
    ap.add_argument("--scale-result", type=Path, help="the scale part reads the output of "
                    "a pipeline worker run before (python -m benchmarks.worker pipeline ...) "
                    "from this file instead of starting one")
    ap.add_argument("--scale-note", default="", help="how that run was made (for the report)")
    ap.add_argument("--add", action="store_true", help="keep the parts of OUT's results.json "
                    "and add (or replace) the ones run now")
    ap.add_argument("--as", dest="as_name", help="with --add and one part: store it under "
                    "this name (e.g. a second scale run beside the first)")
    ap.add_argument("--note", action="append", default=[], help="with --add: a line for the "
                    "report's notes (a measurement made outside the suite, what was not run); "
                    "with no --parts, only the notes are added")
    args = ap.parse_args(argv)
    out = args.out or harness.ROOT / "benchmarks" / "results" / ("quick" if args.quick else "")
    parts = args.parts or (QUICK_PARTS if args.quick else PARTS)
    command = "python -m benchmarks " + " ".join(argv if argv is not None else sys.argv[1:])
    if args.add and (out / "results.json").exists():
        results = json.loads((out / "results.json").read_text())
        if args.parts:  # (notes alone measure nothing)
            results.setdefault("added", []).append({"command": command,
                                                    "machine": harness.machine()})
    else:
        results = {"command": command, "quick": args.quick, "machine": harness.machine(),
                   "parts": {}}
    previous = results.get("seconds", 0.0)
    if args.add:
        results.setdefault("notes", []).extend(args.note)
        if args.note and not args.parts:
            parts = []
    start = time.perf_counter()
    failed = False
    for name in parts:
        mod = importlib.import_module(f"benchmarks.{name}")
        ctx = harness.Context(quick=args.quick, part=name,
                              options={"scale_grains": args.scale_grains,
                                       "scaling_max": args.scaling_max,
                                       "scaling_caps": dict(_cap(c) for c in args.scaling_cap),
                                       "scale_result": args.scale_result,
                                       "scale_note": args.scale_note})
        ctx.results = results
        print(f"== {name} (load {harness.load():.2f})", flush=True)
        body = {"doc": (mod.__doc__ or "").strip(), "load": [harness.load()]}
        t = time.perf_counter()
        try:
            mod.run(ctx)
        except Exception as exc:  # a failed part is reported, the others still run
            failed = True
            body["error"] = f"{type(exc).__name__}: {exc}"
            traceback.print_exc()
        failed_checks = [c["what"] for c in ctx.checks if not c["ok"]]
        if failed_checks:
            failed = True
            body.setdefault("error", f"{len(failed_checks)} accuracy check(s) failed: "
                            + "; ".join(failed_checks))
        body.update(seconds=time.perf_counter() - t, lines=ctx.lines, checks=ctx.checks,
                    text=getattr(ctx, "text", ""),
                    figures={k: vars(f) for k, f in ctx.figures.items()})
        body["load"].append(harness.load())
        results["parts"][args.as_name if args.add and args.as_name else name] = body
        results["seconds"] = previous + time.perf_counter() - start
        harness.write(results, out)  # after every part: an interrupted run keeps its figures
    report.write(results, out)
    print(f"wrote {out / 'report.md'} ({results['seconds']:.0f} s)")
    return 1 if failed else 0


def _cap(text):
    task, _, grains = text.partition("=")
    return task, int(grains)


if __name__ == "__main__":
    sys.exit(main())
