"""The deployment matrix (module deployment_matrix): every site we have, WSN-only, at the node
defaults, with the range error model off and with per-anchor biases about a common part
(`bias_spread`); then corridor seeds 1-5 against filters given the true range biases and the
biases the run itself tells. Prints one Markdown section.

Usage: python bench/bench_deployments.py [--no-lias] [--seeds N]
"""
import argparse

from deployment_matrix import (LEARNED_SPREAD, RANGE_ERRORS_OFF, learned_biases, run_data,
                               simulated, sites, true_biases, wsn_only)

SPREAD_M = 0.05  # m: no site of the matrix is more than 0.4 % worse at it than the default
SPREAD = {"range_errors.bias": "per_anchor", "range_errors.bias_spread": SPREAD_M}


def _rejected(counts: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in counts.items()) or "none"


def matrix(include_lias: bool) -> None:
    print("| site | ranges | default RMSE_2d [m] | default NEES | off RMSE_2d [m] | off NEES | "
          "default / off | spread RMSE_2d [m] | spread NEES | spread / default | "
          "rejected ranges (default) |\n|---|---|---|---|---|---|---|---|---|---|---|")
    for site, flat, data in sites(include_lias):
        default, off, spread = (wsn_only(flat, data, settings)
                                for settings in (None, RANGE_ERRORS_OFF, SPREAD))
        print(f"| {site} | {default['ranges']} | **{default['rmse_2d']:.3f}** | "
              f"**{default['nees_mean']:.2f}** | {off['rmse_2d']:.3f} | {off['nees_mean']:.2f} | "
              f"{default['rmse_2d'] / off['rmse_2d']:.3f} | {spread['rmse_2d']:.3f} | "
              f"{spread['nees_mean']:.2f} | {spread['rmse_2d'] / default['rmse_2d']:.3f} | "
              f"{_rejected(default['rejected'])} |", flush=True)


def corridor_seeds(seeds: int) -> None:
    print("\n`corridor` seeds against filters given biases (each range less its link's bias, "
          "bias states off): each link's true bias; only their mean (the part a common bias "
          "state can learn; the links' differences, +-0.03 m, trade against the bearing from a "
          "2 m cluster); each link's bias as the run itself tells it (`learned`: the last "
          "estimate of a WSN-only filter with per-anchor biases, `bias_spread` "
          f"{LEARNED_SPREAD} m, which has seen every range):\n\n"
          "| seed | default RMSE_2d [m] | NEES | true-bias RMSE_2d [m] | NEES | "
          "default / true-bias | true mean bias RMSE_2d [m] | default / true mean bias | "
          "learned-bias RMSE_2d [m] | learned / true-bias | rejected ranges |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|")
    for seed in range(1, seeds + 1):
        flat, run = simulated("corridor", seed)
        data = run_data(run)
        default = wsn_only(flat, data)
        given, common, learned = (
            wsn_only(flat, run_data(run, biases), {"range_errors.bias": "none"})
            for biases in (true_biases(run), true_biases(run, mean=True),
                           learned_biases(flat, data)))
        print(f"| {seed} | {default['rmse_2d']:.3f} | {default['nees_mean']:.2f} | "
              f"{given['rmse_2d']:.3f} | {given['nees_mean']:.2f} | "
              f"{default['rmse_2d'] / given['rmse_2d']:.3f} | {common['rmse_2d']:.3f} | "
              f"{default['rmse_2d'] / common['rmse_2d']:.3f} | {learned['rmse_2d']:.3f} | "
              f"{learned['rmse_2d'] / given['rmse_2d']:.3f} | {_rejected(default['rejected'])} |",
              flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--no-lias", action="store_true", help="leave out the LIAS recordings")
    parser.add_argument("--seeds", type=int, default=5, help="corridor seeds (default 5)")
    args = parser.parse_args()
    print("## Deployment matrix: the radio half on every site, WSN-only\n\n"
          "`python bench/bench_deployments.py`. Default: the node's range error model; off: "
          "`range_errors` bias none, correlated_sigma 0, noise_window 0, excess_huber_k 0 (a "
          "plain white-noise EKF with each Range's variance); spread: `range_errors` bias "
          f"per_anchor, bias_spread {SPREAD_M} m (the anchors' biases about a common "
          "part). NEES of the 2-D position (2 when "
          "honest). Bundled bags from `make bags`; corridor, platform and sparse have range "
          "errors as real UWB has them (module sim.uwb); LIAS-CUHKSZ where ../shared/data is "
          "present.\n")
    matrix(not args.no_lias)
    corridor_seeds(args.seeds)


if __name__ == "__main__":
    main()
