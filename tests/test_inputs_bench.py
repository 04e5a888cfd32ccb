"""`st3m bench sim` refuses a batch it cannot build, before any timing."""

from __future__ import annotations

import pytest

from st3m.cli.main import main
from st3m.errors import St3mError
from st3m.sim.bench import bench_sim


@pytest.mark.parametrize("n", [0, -1])
def test_bench_sim_refuses_an_empty_batch(n):
    with pytest.raises(St3mError, match=r"batch size must be >= 1"):
        bench_sim(n=n, min_time=0.0)


def test_cli_bench_sim_negative_n_is_exit_code_2(capsys):
    assert main(["bench", "sim", "--n", "-1"]) == 2
    assert "--n" in capsys.readouterr().err
