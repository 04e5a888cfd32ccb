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


def test_auth_cost_known_answers():
    from st3m.firmware.auth_bench import compressions_per_frame, m7_compress_instructions, wire_budget
    from st3m.protocol.messages import MessageType

    # signed bytes 33 (COMMAND), 14 (ARM), 61 (TELEMETRY), 41 (STATUS) -> inner blocks + 1 outer
    types = (MessageType.COMMAND, MessageType.ARM, MessageType.TELEMETRY, MessageType.STATUS)
    assert [compressions_per_frame(t) for t in types] == [2, 2, 3, 2]
    n, source = m7_compress_instructions()
    assert 1000 < n < 10000 and source
    w = wire_budget()
    assert (w["up_bytes_per_s"], w["down_bytes_per_s"]) == (4700, 7555)
    assert w["up_share"] < 0.70 and w["down_share"] < 0.70


def test_bench_auth_small_run_reports_figures():
    from st3m.firmware.auth_bench import bench_auth

    res = bench_auth(n_frames=500, repeat=1)
    assert res["host_rx_auth_us_per_frame"] > 0 and res["host_rx_v1_us_per_frame"] > 0
    assert res["m7"]["TELEMETRY"]["compressions"] == 3
    assert res["m7"]["COMMAND"]["m7_cycles"] == 2 * res["m7_compress_instructions"]
