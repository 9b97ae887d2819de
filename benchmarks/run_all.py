"""Run every benchmark once and write what they print, with the machine and the date.

    python3 benchmarks/run_all.py [--doc docs/performance.md] [--out FILE]

Each benchmark (bench_integrators, bench_overhead, bench_rhs, bench_cosim, bench_sweep, bench_identify,
bench_own_model, bench_calibrate, bench_model_fit) runs in its own process, one after the other; its
standard output is kept verbatim. --out writes the report as a
text file; --doc (or --readme) replaces the page's section between the markers below with it, so the
performance figures in docs/performance.md are exactly one run's output (about 15 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

BENCHMARKS = ("bench_integrators", "bench_overhead", "bench_rhs", "bench_cosim", "bench_sweep", "bench_identify",
              "bench_own_model", "bench_calibrate", "bench_model_fit")
BEGIN, END = "<!-- benchmarks:begin (written by benchmarks/run_all.py) -->", "<!-- benchmarks:end -->"


def machine() -> str:
    """One line per fact about this machine and the software measured."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import casadi
    import fmpy
    import numpy
    import scipy
    from beermat_fmi.fmu_build.compiler import compiler_id
    return "\n".join([
        f"date: {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC",
        f"machine: {cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}",
        f"python {platform.python_version()}, casadi {casadi.__version__}, fmpy {fmpy.__version__}, "
        f"numpy {numpy.__version__}, scipy {scipy.__version__}; C compiler {compiler_id()}",
    ])


def run(name: str) -> tuple[str, float]:
    """(what benchmark `name` printed, seconds it took)."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(Path(__file__).parent / f"{name}.py")], capture_output=True,
                          text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{name} failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
    return proc.stdout.rstrip(), time.perf_counter() - t0


def report() -> str:
    parts = [machine()]
    for name in BENCHMARKS:
        out, seconds = run(name)
        parts.append(f"== benchmarks/{name}.py ({seconds:.0f} s)\n{out}")
    return "\n\n".join(parts) + "\n"


def into_readme(readme: Path, text: str) -> None:
    """Replace the section of a page (docs/performance.md) between BEGIN and END with text (as a code block)."""
    content = readme.read_text()
    if BEGIN not in content or END not in content:
        raise SystemExit(f"{readme} has no section between {BEGIN!r} and {END!r}")
    head, rest = content.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    readme.write_text(f"{head}{BEGIN}\n```\n{text}```\n{END}{tail}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--doc", "--readme", dest="readme", type=Path,
                    help="the page to update between the benchmark markers (docs/performance.md)")
    ap.add_argument("--out", type=Path, help="also write the report to this file")
    args = ap.parse_args(argv)
    text = report()
    print(text, end="")
    if args.out:
        args.out.write_text(text)
    if args.readme:
        into_readme(args.readme, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
