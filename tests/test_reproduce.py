import csv

import pytest

from st3m.control.factory import DEFAULT_POLICY
from st3m.errors import St3mError
from st3m.eval.reproduce import PAPER_TABLE2, ReproConfig, read_progress, write_report


def _progress(path, rows):
    path.mkdir(parents=True)
    with open(path / "progress.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["timesteps", "wall_s", "k", "mean_return", "mean_distance", "crash_rate"])
        w.writerows(rows)


def test_missing_progress_is_a_clear_error(tmp_path):
    with pytest.raises(St3mError, match="train the run first"):
        read_progress(tmp_path / "nope")


@pytest.mark.slow
def test_report_from_measurements(tmp_path, vehicle):
    if not DEFAULT_POLICY.is_file():
        pytest.skip("no shipped policy")
    _progress(tmp_path / "prog", [[8192, 1.0, 0, 100.0, 5.0, 1.0], [16384, 2.0, 1, 900.0, 1.0, 0.0]])
    _progress(tmp_path / "direct", [[8192, 1.0, 10, 50.0, 9.0, 1.0], [16384, 2.0, 10, 300.0, 6.0, 0.5]])
    cfg = ReproConfig(
        policy=DEFAULT_POLICY,
        progressive_run=tmp_path / "prog",
        direct_run=tmp_path / "direct",
        seeds=1,
        k_values=(10.0,),
    )
    path = write_report(vehicle, cfg, tmp_path / "docs", "st3m reproduce ...")
    text = path.read_text()
    paper_pitch = PAPER_TABLE2["st3m"]["pitch_mean_abs_deg"] / PAPER_TABLE2["pid"]["pitch_mean_abs_deg"]
    assert f"{100 * paper_pitch:.2f} %" in text  # the paper's 42.57 % beside ours
    assert "Progressive training ends higher (900 against 300" in text
    assert "## Hover acceptance" in text and "| ST3M, bare policy |" in text  # both rows, measured
    assert "/100 |" in text
    assert "## Beyond the paper: the track controller" in text and "| suite-figure-eight | track |" in text
    for fig in ("fig6_training.png", "fig7_transition.png", "fig8_k_tradeoff.png"):
        assert (tmp_path / "docs" / "figures" / fig).stat().st_size > 1000
