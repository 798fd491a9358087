"""`make demo`: the paper's experiment offline and live.

1. simulate the two hallway runs and `evaluate` them (paper and sequential mode);
2. replay each bag through the live graph (bag_play -> fusion_node -> bag_record, separate
   processes on a private localhost-only DDS domain) and score what fusion_node published;
3. drive fusion_node from a serial transceiver: transceiver_emulator -> pty -> ranging_driver.
"""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

import yaml

from . import cli
from .evaluate import evaluate
from .graph_demo import emulator_through_driver, play_through_fusion
from .sim.simulate import scenario_params, write_bag
from .sim.scenarios import SCENARIOS
from .sim.simulation import simulate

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


def live_demo(runs: list[tuple[str, Path, Path]], folder: Path, rate: float) -> None:
    """Replay the bags through the live graph and drive it from the emulated transceiver."""
    rows = []
    for name, bag, params in runs:
        out = folder / f"{name}-live"
        if out.exists():
            shutil.rmtree(out)
        out.mkdir(parents=True)
        result = play_through_fusion(bag, params, out, rate)
        rows.append((name, "live", result))
        print(f"{name}: bag_play -> fusion_node -> bag_record: {result['counts']}")
    print("\n## Live: bag_play -> fusion_node (separate processes)\n\n" + table(rows))
    name, bag, params = runs[0]
    out = folder / f"{name}-driver"
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    range_sigma = SCENARIOS[name](1).range_sigma
    counts = emulator_through_driver(bag, params, out, range_sigma)["counts"]
    print(f"\n## Serial: transceiver_emulator -> pty -> ranging_driver -> fusion_node\n\n"
          f"{name}: {counts.get('/tags/tag_1/ranges', 0)} ranges published by the driver (5 % of "
          f"the frames garbled on the line), {counts.get('/fused_pose', 0)} fused poses; logs in "
          f"{out}/")


def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    parser = cli.parser(PROG, __doc__)
    parser.add_argument("--output-dir", type=Path, default=Path("out/demo"))
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--rate", type=float, default=2.0, help="bag_play speed of the live part")
    parser.add_argument("--offline-only", action="store_true", help="skip the live graph")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> None:
        args.output_dir.mkdir(parents=True, exist_ok=True)
        rows, runs = [], simulate_runs(args.output_dir, args.seed)
        for name, bag, params in runs:
            for mode in ("paper", "sequential"):
                result = evaluate(bag, params, args.output_dir / f"{name}-{mode}", mode)
                rows.append((name, mode, result))
        print("## Offline: evaluate\n\n" + table(rows))
        print(f"\nplots and CSVs: {args.output_dir}/<run>-<mode>/")
        if not args.offline_only:
            live_demo(runs, args.output_dir, args.rate)

    return cli.run(PROG, body)


if __name__ == "__main__":
    sys.exit(main())
