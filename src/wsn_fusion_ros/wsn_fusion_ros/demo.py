"""`make demo`: simulate the paper's two hallway runs, evaluate them, print WSN-only vs fused."""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

import yaml

from . import cli
from .evaluate import evaluate
from .simulate import scenario_params, write_bag
from .simulation import SCENARIOS, simulate

PROG = "demo"
RUNS = ("hallway_away", "hallway_towards")


def simulate_runs(folder: Path, seed: int) -> list[tuple[str, Path, Path]]:
    """Write the hallway bags and their params files into `folder`."""
    runs = []
    for name in RUNS:
        scenario = SCENARIOS[name](seed)
        bag, params = folder / name, folder / f"{name}.yaml"
        if bag.exists():
            shutil.rmtree(bag)
        write_bag(simulate(scenario), bag)
        params.write_text(yaml.safe_dump(scenario_params(scenario), sort_keys=False))
        runs.append((name, bag, params))
    return runs


def table(rows: list[tuple[str, str, dict]]) -> str:
    """Markdown table of RMSE per axis, mean sigma_x and NEES, WSN-only vs fused."""
    lines = ["| run | mode | filter | RMSE x [m] | RMSE y [m] | RMSE 2D [m] | mean sigma x [m] | NEES |",
             "|---|---|---|---|---|---|---|---|"]
    for name, mode, result in rows:
        for which in ("wsn", "fused"):
            m = result[which]
            lines.append(f"| {name} | {mode} | {which} | {m['rmse_x']:.3f} | {m['rmse_y']:.3f} | "
                         f"{m['rmse_2d']:.3f} | {m['sigma_x_mean']:.3f} | {m['nees_mean']:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    parser = cli.parser(PROG, __doc__)
    parser.add_argument("--output-dir", type=Path, default=Path("out/demo"))
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> None:
        args.output_dir.mkdir(parents=True, exist_ok=True)
        rows = []
        for name, bag, params in simulate_runs(args.output_dir, args.seed):
            for mode in ("paper", "sequential"):
                result = evaluate(bag, params, args.output_dir / f"{name}-{mode}", mode)
                rows.append((name, mode, result))
        print(table(rows))
        print(f"\nplots and CSVs: {args.output_dir}/<run>-<mode>/")

    return cli.run(PROG, body)


if __name__ == "__main__":
    sys.exit(main())
