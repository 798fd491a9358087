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
