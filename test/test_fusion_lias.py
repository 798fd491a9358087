"""Real UWB data (LIAS-CUHKSZ planar set, ../shared/data): the WSN-only filter tracks the trolley."""
import subprocess
import sys
from pathlib import Path

import pytest

from wsn_fusion_ros.evaluate import evaluate

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "uwb-lias-planar"


@pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data/uwb-lias-planar is not present")
def test_ranges_only_filter_on_real_uwb_ranges(tmp_path):
    bag = tmp_path / "lias_fast_tag0"
    subprocess.run([sys.executable, str(ROOT / "bench" / "lias_to_bag.py"), str(bag),
                    "--max-seconds", "20"], check=True, capture_output=True)
    result = evaluate(bag, bag.with_suffix(".yaml"), tmp_path / "out")
    assert result["fused"] == result["wsn"]  # no camera in this data set
    assert result["counts"]["ranges"] > 20 * 100 * 7
    assert result["wsn"]["rmse_2d"] < 0.35


@pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data/uwb-lias-planar is not present")
def test_learned_range_errors_make_the_covariance_honest_on_real_uwb(tmp_path):
    """Issue 13's bar on the whole fast run, default settings: NEES <= 4 and RMSE_2d <= 0.18 m
    (0.205 m and NEES 56 with white range noise), and a learned common bias near the mean of
    the offline per-anchor residuals (+0.21 m)."""
    bag = tmp_path / "lias_fast_tag0"
    subprocess.run([sys.executable, str(ROOT / "bench" / "lias_to_bag.py"), str(bag)], check=True,
                   capture_output=True)
    result = evaluate(bag, bag.with_suffix(".yaml"), tmp_path / "out")
    assert result["wsn"]["nees_mean"] <= 4.0 and result["wsn"]["rmse_2d"] <= 0.18
    learned = result["range_errors"]["tag_0"]["wsn"]
    assert all(abs(values["bias_m"] - 0.21) < 0.05 for values in learned.values())
