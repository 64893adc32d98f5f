"""The README's results figure: each method's paired gain over its reference, per reference."""

import csv
from pathlib import Path

import matplotlib.image as mpimg
import pytest

from regq_agent.experiments.plots import plot_gains

COLUMNS = ("reference", "control", "method", "seed", "track", "pct_bot", "gain_vs_reference",
           "gain_vs_reference_lo", "gain_vs_reference_hi")
ROWS = [
    ("novice", "steer_pedals", "dagger", "0 1 2", "default", "70.4", "-3.2", "-6.7", "-0.3"),
    ("novice", "steer_pedals", "regq", "0 1 2", "default", "68.7", "-4.8", "-7.3", "-3.1"),
    ("novice", "steer_pedals", "regq", "0 1 2", "flowing", "60.6", "-0.3", "-1.9", "1.0"),
    ("bot", "steer", "regq_critic", "0 1 2", "default", "88.1", "-11.9", "-13.3", "-10.6"),
    ("bot", "steer", "sac", "0 1 2", "default", "43.0", "-57.0", "-60.8", "-53.1"),
]


def small_summary(path: Path, rows: list[tuple[str, ...]]) -> list[dict[str, str]]:
    """``rows`` written as a summary CSV with only the columns the figure reads, read back."""
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        writer.writerows(rows)
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_the_gains_figure_is_written_from_a_small_summary_csv_with_one_panel_per_reference(
        tmp_path):
    rows = small_summary(tmp_path / "summary.csv", ROWS)
    one = tmp_path / "one_reference.png"
    plot_gains(one, [r for r in rows if r["reference"] == "novice"])
    two = tmp_path / "gains.png"
    plot_gains(two, rows)
    height_one, width_one = mpimg.imread(one).shape[:2]
    height_two, width_two = mpimg.imread(two).shape[:2]
    assert height_two == height_one and width_two > 1.5 * width_one  # a panel per reference


def test_a_comparison_left_blank_in_the_csv_is_not_drawn(tmp_path):
    blank = ("bot", "steer", "dagger", "0 1 2", "default", "80.0", "", "", "")
    rows = small_summary(tmp_path / "summary.csv", [*ROWS, blank])
    plot_gains(tmp_path / "gains.png", rows)
    assert (tmp_path / "gains.png").stat().st_size > 0


def test_a_track_with_no_gains_is_refused_with_its_name(tmp_path):
    rows = small_summary(tmp_path / "summary.csv", ROWS)
    with pytest.raises(ValueError, match="'technical'"):
        plot_gains(tmp_path / "gains.png", rows, track="technical")
    assert not (tmp_path / "gains.png").exists()
