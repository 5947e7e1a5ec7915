import importlib.util
import json
from pathlib import Path

import pytest

from hexotica import cli
from hexotica.bench import codec


def test_bench_codec_prints_a_table_and_writes_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "codec.json"
    assert cli.main(["bench", "codec", "--frames", "40", "--repeat", "1", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "hexotica by message" in printed
    result = json.loads(out.read_text())
    assert result["benchmark"] == "codec"
    assert result["frames"] == 40
    rows = {r["codec"]: r for r in result["rows"]}
    ours = rows["hexotica"]
    assert ours["stream_recovered"] == ours["stream_sent"] == 40
    for row in rows.values():
        assert row["encode_us"] > 0
        assert row["decode_us"] > 0
    installed = {name for name, (mod, _) in codec.PEERS.items() if importlib.util.find_spec(mod)}
    assert set(rows) == {
        "hexotica",
        "hexotica, construct reference",
        "C floor (COBS, CRC, struct)",
        *installed,
    }
    assert set(result["skipped"]) == set(codec.PEERS) - installed
    assert result["ratios"]["decode_vs_c_floor"] > 0
    by_message = {r["codec"]: r["interned"] for r in result["hexotica_by_message"]}
    assert by_message == {"MoveLeg": False, "ReqStatus": True, "SndStatus": False, "Ack": True}
    targets = {"decode_at_most_1.5_us"}
    if "pymodbus RTU framer" in installed:
        targets |= {"decode_at_most_0.3x_pymodbus_rtu", "encode_at_most_pymodbus_rtu"}
        assert result["ratios"]["decode_vs_pymodbus"] > 0
    assert set(result["targets"]) == targets


def test_a_missing_peer_is_skipped_and_said(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name == "pymavlink" else real(name, *a),
    )
    assert cli.main(["bench", "codec", "--frames", "8", "--repeat", "1"]) == 0
    assert "skipped pymavlink v2: pymavlink is not installed" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["--frames", "2"], "--frames: expected an integer >= 4 and <= 1000000, got 2"),
        (["--frames", "1e9"], "--frames: expected an integer >= 4"),
        (["--frames", "2000000000"], "--frames: expected an integer >= 4 and <= 1000000"),
        (["--repeat", "0"], "--repeat: expected an integer >= 1 and <= 100, got 0"),
        (["--seed", "x"], "--seed: expected an integer, got 'x'"),
    ],
)
def test_bad_arguments_exit_2_saying_what_is_allowed(
    argv: list[str], said: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "codec", *argv])
    assert exc.value.code == 2
    assert said in capsys.readouterr().err
