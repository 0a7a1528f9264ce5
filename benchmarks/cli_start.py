"""The command line's start: CPU time of ``objnav --help`` and the heavy libraries it imports.

    python benchmarks/cli_start.py [--runs 3] [--against PATH] [--json]

Every command starts by building the whole command line (typer reads each command's
options), so what ``--help`` costs, every command pays before it does anything; a user
who mistypes a flag waits that long for the error. Each run is a fresh interpreter
(``python -c`` running the ``objnav`` app with ``--help``); its user + system CPU time comes
from the kernel's accounting of finished children (``getrusage(RUSAGE_CHILDREN)``), steadier than wall
clock on a shared machine, and the child reports which of the heavy libraries (torch,
scipy, skfmm, trimesh, matplotlib, ray) it imported. ``--against PATH`` times another
checkout's ``src/`` (put first on ``PYTHONPATH``; e.g. ``git worktree add /tmp/old HEAD~3``)
in the same run, the two alternating, and prints the ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
from pathlib import Path

HEAVY = ("torch", "scipy", "skfmm", "trimesh", "matplotlib", "ray")
DEFAULT_RUNS = 3
# The child builds the command line as the console script does, prints its help, then names
# the heavy libraries (given as its arguments) it imported.
CHILD = """
import sys
heavy = sys.argv[1:]
sys.argv = ["objnav", "--help"]
from objnav.cli import app
try:
    app(prog_name="objnav")
except SystemExit:
    pass
import objnav
sys.stderr.write("OBJNAV_FROM " + objnav.__file__ + "\\n" + "HEAVY " + ",".join(m for m in heavy if m in sys.modules) + "\\n")
"""


def one_run(src: Path | None) -> dict[str, object]:
    """CPU seconds of one ``--help`` and the heavy modules it imported (``src``: another checkout's)."""
    env = os.environ.copy()
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(src), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)  # children run one at a time: the delta is this one's
    proc = subprocess.run([sys.executable, "-c", CHILD, *HEAVY], env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    lines = dict(line.split(" ", 1) for line in proc.stderr.splitlines() if line.startswith(("OBJNAV_FROM ", "HEAVY ")))
    if proc.returncode != 0 or "HEAVY" not in lines:
        raise SystemExit(f"objnav --help failed (exit {proc.returncode}):\n{proc.stderr}")
    return {"cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
            "heavy": [m for m in lines["HEAVY"].split(",") if m], "objnav": lines["OBJNAV_FROM"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=DEFAULT_RUNS, help="fresh interpreters per checkout")
    parser.add_argument("--against", type=Path, help="another checkout, timed alternately in the same run")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of lines")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error(f"--runs {args.runs}: must be >= 1")
    if args.against is not None and not (args.against / "src" / "objnav").is_dir():
        parser.error(f"--against {args.against}: no src/objnav there (a checkout of objnav)")
    cases = {"this checkout": None, **({str(args.against): args.against / "src"} if args.against else {})}
    runs: dict[str, list[dict[str, object]]] = {name: [] for name in cases}
    for _ in range(args.runs):
        for name, src in cases.items():
            runs[name].append(one_run(src))
    report = {name: {"cpu_s": [round(float(r["cpu_s"]), 3) for r in rs],
                     "median_cpu_s": round(statistics.median(float(r["cpu_s"]) for r in rs), 3),
                     "heavy_imports": rs[-1]["heavy"], "objnav": rs[-1]["objnav"]} for name, rs in runs.items()}
    if args.against is not None:
        report["ratio_this_to_against"] = round(report["this checkout"]["median_cpu_s"]
                                                / report[str(args.against)]["median_cpu_s"], 3)
    if args.json:
        print(json.dumps(report, indent=1))
        return
    for name, r in report.items():
        if name == "ratio_this_to_against":
            print(f"ratio (this / against): {r:.2f}")
            continue
        heavy = ", ".join(r["heavy_imports"]) or "none"
        print(f"{name}: objnav --help {r['median_cpu_s']:.2f} s CPU (median of {r['cpu_s']}); "
              f"heavy imports: {heavy}; objnav from {r['objnav']}")


if __name__ == "__main__":
    main()
