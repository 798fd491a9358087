"""Runs every bench/bench_*.py script and writes their Markdown sections into one report.

Each script prints one Markdown section (starting with `## `) on stdout; numbers are ratios
against a baseline measured in the same run, because absolute timings are noisy on shared machines.
"""
import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--output", type=Path, default=Path("BENCHMARKS.md"))
    parser.add_argument("scripts", nargs="*", help="bench scripts to run (default: all)")
    parser.add_argument("--full-soak", action="store_true",
                        help="bench_soak.py with its hour of data (10 min) instead of --quick")
    args = parser.parse_args()
    scripts = [Path(s) for s in args.scripts] or sorted(HERE.glob("bench_*.py"))
    sections, failed = [], []
    for script in scripts:
        print(f"running {script.name} ...", file=sys.stderr, flush=True)
        extra = ["--quick"] if script.name == "bench_soak.py" and not args.full_soak else []
        done = subprocess.run([sys.executable, str(script), *extra], capture_output=True,
                              text=True)
        if done.returncode != 0:
            failed.append(script.name)
            sys.stderr.write(done.stderr)
            continue
        sections.append(done.stdout.strip())
    header = (
        "# Benchmarks\n\nWritten by `make bench` (`python bench/run.py`) on "
        f"{time.strftime('%Y-%m-%d')}; each number is a ratio against a baseline measured in the "
        "same run on the same machine (2 cores here), so it survives a noisy host.\n"
    )
    args.output.write_text("\n\n".join([header, *sections]) + "\n")
    print(f"wrote {args.output}", file=sys.stderr)
    if failed:
        print(f"error: bench script(s) failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
