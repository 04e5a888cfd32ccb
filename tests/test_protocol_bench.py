"""`st3m bench protocol`: the figures are produced and the command is registered (not a speed test)."""

from __future__ import annotations

from st3m.cli.main import main
from st3m.protocol import Decoder
from st3m.protocol.bench import bench_protocol, traffic


def test_traffic_is_command_telemetry_pairs():
    data = traffic(300)
    assert len(data) == 300 * 90
    out = Decoder().feed(data)
    assert len(out) == 600
    assert [type(d.message).__name__ for d in out[:2]] == ["Command", "Telemetry"]


def test_bench_protocol_small_run_reports_figures():
    res = bench_protocol(c_megabytes=0.2, py_frames=2000, repeat=1)
    assert res["python_frames"] == 2000
    for key in ("c_mb_per_s", "c_frames_per_s", "python_frames_per_s", "python_mb_per_s"):
        assert res[key] > 0


def test_bench_protocol_is_a_bench_subcommand(capsys):
    assert main(["bench", "--help"]) == 0
    assert "protocol" in capsys.readouterr().out
