"""The deployment matrix (module deployment_matrix): every site we have, WSN-only, at the node
defaults and with the range error model off; then corridor seeds 1-5 against a filter given the
true range biases. Prints one Markdown section.

Usage: python bench/bench_deployments.py [--no-lias] [--seeds N]
"""
import argparse

from deployment_matrix import (RANGE_ERRORS_OFF, run_data, simulated, sites, wsn_only)


def _rejected(counts: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in counts.items()) or "none"


def matrix(include_lias: bool) -> None:
    print("| site | ranges | default RMSE_2d [m] | default NEES | off RMSE_2d [m] | off NEES | "
          "default / off | rejected ranges (default) |\n|---|---|---|---|---|---|---|---|")
    for site, flat, data in sites(include_lias):
        default, off = wsn_only(flat, data), wsn_only(flat, data, RANGE_ERRORS_OFF)
        ratio = default["rmse_2d"] / off["rmse_2d"]
        print(f"| {site} | {default['ranges']} | **{default['rmse_2d']:.3f}** | "
              f"**{default['nees_mean']:.2f}** | {off['rmse_2d']:.3f} | {off['nees_mean']:.2f} | "
              f"{ratio:.3f} | {_rejected(default['rejected'])} |", flush=True)


def corridor_seeds(seeds: int) -> None:
    print("\n`corridor` seeds against a filter given each link's true bias (its ranges less the "
          "bias, bias states off), and one given only their mean (the part a common bias state "
          "can learn; the links' differences, +-0.03 m, trade against the bearing from a 2 m "
          "cluster):\n\n| seed | default RMSE_2d [m] | NEES | true-bias RMSE_2d [m] | NEES | "
          "default / true-bias | true mean bias RMSE_2d [m] | default / true mean bias | "
          "rejected ranges |\n|---|---|---|---|---|---|---|---|---|")
    for seed in range(1, seeds + 1):
        flat, run = simulated("corridor", seed)
        default = wsn_only(flat, run_data(run))
        given, common = (wsn_only(flat, run_data(run, true_bias=which),
                                  {"range_errors.bias": "none"}) for which in ("link", "common"))
        print(f"| {seed} | {default['rmse_2d']:.3f} | {default['nees_mean']:.2f} | "
              f"{given['rmse_2d']:.3f} | {given['nees_mean']:.2f} | "
              f"{default['rmse_2d'] / given['rmse_2d']:.3f} | {common['rmse_2d']:.3f} | "
              f"{default['rmse_2d'] / common['rmse_2d']:.3f} | {_rejected(default['rejected'])} |",
              flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--no-lias", action="store_true", help="leave out the LIAS recordings")
    parser.add_argument("--seeds", type=int, default=5, help="corridor seeds (default 5)")
    args = parser.parse_args()
    print("## Deployment matrix: the radio half on every site, WSN-only\n\n"
          "`python bench/bench_deployments.py`. Default: the node's range error model; off: "
          "`range_errors` bias none, correlated_sigma 0, noise_window 0, excess_huber_k 0 (a "
          "plain white-noise EKF with each Range's variance). NEES of the 2-D position (2 when "
          "honest). Bundled bags from `make bags`; corridor, platform and sparse have range "
          "errors as real UWB has them (module sim.uwb); LIAS-CUHKSZ where ../shared/data is "
          "present.\n")
    matrix(not args.no_lias)
    corridor_seeds(args.seeds)


if __name__ == "__main__":
    main()
