"""benchmarks/model_aware_gain.py: the gain log counts each path's episodes for any number of paths."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import model_aware_gain


@pytest.mark.parametrize("n_paths", [4, 16])
def test_rows_count_episodes_of_every_path(n_paths: int) -> None:
    args = model_aware_gain.make_parser().parse_args(
        [
            "--h",
            "1e-2",
            "--n-paths",
            str(n_paths),
            "--vector-steps",
            "300",
            "--log-every",
            "150",
            "--window-length",
            "1",
            "--advantage-gradient",
            "window_start",
        ]
    )
    args.final_learning_rate = args.learning_rate
    rows = model_aware_gain.run(0, args)
    assert [row["vector_steps"] for row in rows] == [150, 300]
    # 300 vector steps of n_paths paths at h = 0.01 (T = 1): 3 episodes per path
    assert rows[-1]["episodes"] == pytest.approx(3 * n_paths)
    assert rows[-1]["n_paths"] == n_paths
    assert all(abs(row["gain"]) < 10 for row in rows)
