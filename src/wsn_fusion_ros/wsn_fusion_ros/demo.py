"""`make demo`: the paper's experiment offline and live, then what the product is for.

1. simulate the two hallway runs and `evaluate` them (paper and sequential mode);
2. replay each bag through the live graph (bag_play -> fusion_node -> bag_record, separate
   processes on a private localhost-only DDS domain) and score what fusion_node published;
3. drive fusion_node from a serial transceiver: transceiver_emulator -> pty -> ranging_driver;
4. play a simulated tram stop through fusion_node and print who boarded and who alighted, each
   event's latency against the truth, and the registration timeline plot.
"""
from __future__ import annotations

import shutil
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import yaml

from . import cli, registration_report
from .evaluate import evaluate
from .evaluation import load_bag
from .graph_demo import emulator_through_driver, play_through_fusion, registration_through_fusion
from .params import build_config, load_params_file
from .sim.simulate import scenario_params, write_bag
from .sim.scenarios import SCENARIOS
from .sim.simulation import simulate

PROG = "demo"
RUNS = ("hallway_away", "hallway_towards")
REGISTRATION_RUN = "tram_stop"
REGISTRATION_SEED = 6  # the shortest stop of seeds 1-10 (45 s, 43 tags): the demo plays it in real time


def simulate_runs(folder: Path, seed: int, names: tuple[str, ...] = RUNS
                  ) -> list[tuple[str, Path, Path]]:
    """Write the scenarios' bags and their params files into `folder`."""
    runs = []
    for name in names:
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


def fresh_folder(folder: Path) -> Path:
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    return folder


def live_demo(runs: list[tuple[str, Path, Path]], folder: Path, rate: float) -> None:
    """Replay the bags through the live graph and drive it from the emulated transceiver."""
    rows = []
    for name, bag, params in runs:
        out = fresh_folder(folder / f"{name}-live")
        result = play_through_fusion(bag, params, out, rate)
        rows.append((name, "live", result))
        print(f"{name}: bag_play -> fusion_node -> bag_record: {result['counts']}")
    print("\n## Live: bag_play -> fusion_node (separate processes)\n\n" + table(rows))
    name, bag, params = runs[0]
    out = fresh_folder(folder / f"{name}-driver")
    range_sigma = SCENARIOS[name](1).range_sigma
    counts = emulator_through_driver(bag, params, out, range_sigma)["counts"]
    print(f"\n## Serial: transceiver_emulator -> pty -> ranging_driver -> fusion_node\n\n"
          f"{name}: {counts.get('/tags/tag_1/ranges', 0)} ranges published by the driver (5 % of "
          f"the frames garbled on the line), {counts.get('/fused_pose', 0)} fused poses; logs in "
          f"{out}/")


def registration_demo(run: tuple[str, Path, Path], folder: Path, seed: int) -> None:
    """A tram stop through fusion_node (real time): boardings and alightings against the truth."""
    name, bag, params = run
    out = fresh_folder(folder / f"{name}-live")
    transitions, late = registration_through_fusion(bag, params, out, rate=1.0)
    config = build_config(load_params_file(params), require_camera=False)
    truth = {tag: track for tag, track in load_bag(bag, config.tag_ids).truth.items() if track}
    registration_report.write_events(out / "registration_events.csv", transitions)
    registration_report.timeline_plot(out / "registration.png", transitions, truth,
                                      config.registration, f"{name} seed {seed}: recorded "
                                      "from fusion_node")
    print(f"\n## Registration: {name} (seed {seed}, {len(truth)} tags) -> fusion_node\n")
    print(registration_table(registration_report.event_rows(transitions, truth,
                                                            config.registration),
                             min(t for track in truth.values() for t, _, _ in track)))
    for which, score in registration_report.score(transitions, truth, config.registration).items():
        median = score["median_latency_s"]
        print(f"{which}: {score['matched_crossings']}/{score['true_crossings']} crossings "
              f"registered, {score['false_registrations']} false, "
              f"{score['missed_registrations']} missed, {score['double_toggles']} double toggles, "
              f"median latency {'-' if median is None else f'{median:.2f}'} s")
    if any(late.values()):
        print(f"fusion_node fell behind the bag (refused as late: {late}): this machine was too "
              "busy, so latencies are longer than on a free one")
    print(f"events and timeline: {out}/registration_events.csv, {out}/registration.png")


def registration_table(rows: list, t0: float) -> str:
    """Markdown: each true boarding / alighting with both filters' latency, and each error."""
    def cell(latency: dict, which: str) -> str:
        if not latency:
            return ""
        return "missed" if latency[which] is None else f"{latency[which]:.2f}"
    lines = ["| t [s] | tag | event | fused latency [s] | WSN-only latency [s] |",
             "|---|---|---|---|---|"]
    lines += [f"| {t - t0:.1f} | {tag} | {what} | {cell(latency, 'fused')} | "
              f"{cell(latency, 'wsn')} |" for t, tag, what, latency in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    parser = cli.parser(PROG, __doc__)
    parser.add_argument("--output-dir", type=Path, default=Path("out/demo"))
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--rate", type=float, default=2.0, help="bag_play speed of the hallway runs")
    parser.add_argument("--tram-seed", type=int, default=REGISTRATION_SEED,
                        help="seed of the tram stop played through fusion_node in real time")
    parser.add_argument("--offline-only", action="store_true", help="skip the live graph")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> None:
        args.output_dir.mkdir(parents=True, exist_ok=True)
        with ProcessPoolExecutor(max_workers=1) as pool:  # the tram simulates on the other core
            tram = (None if args.offline_only else
                    pool.submit(simulate_runs, args.output_dir, args.tram_seed, (REGISTRATION_RUN,)))
            rows, runs = [], simulate_runs(args.output_dir, args.seed)
            for name, bag, params in runs:
                for mode in ("paper", "sequential"):
                    result = evaluate(bag, params, args.output_dir / f"{name}-{mode}", mode)
                    rows.append((name, mode, result))
            print("## Offline: evaluate\n\n" + table(rows))
            print(f"\nplots and CSVs: {args.output_dir}/<run>-<mode>/")
            if tram:
                live_demo(runs, args.output_dir, args.rate)
                registration_demo(tram.result()[0], args.output_dir, args.tram_seed)

    return cli.run(PROG, body)


if __name__ == "__main__":
    sys.exit(main())
