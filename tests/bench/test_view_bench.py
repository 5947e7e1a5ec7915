import json
from pathlib import Path

import pytest

from hexotica import cli
from hexotica.bench.chromium import find_chromium


@pytest.mark.skipif(find_chromium() is None, reason="no chromium installed")
def test_bench_view_measures_slices_without_and_with_a_page_drawing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "view.json"
    assert cli.main(["bench", "view", "--slices", "2", "--slice-seconds", "0.5",
                     "--realtime-seconds", "1", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "CPU per simulated second" in printed
    assert "real time, 1 s walk without a page:" in printed
    assert "real time, 1 s walk with the view and a page drawing:" in printed
    res = json.loads(out.read_text())
    alone, paged = res["realtime"]
    assert (alone["page"], paged["page"]) == (False, True)
    for r in (alone, paged):
        assert r["requests"] > 0
        assert {"timeouts", "retries", "collisions"} <= set(r)
    without, with_ = res["slices"]
    assert (without["view"], with_["view"]) == (False, True)
    assert without["frames"] == 0
    assert with_["frames"] > 0  # the page was sent frames while the slice was timed
    assert all(r["cpu_s"] > 0 for r in res["slices"])
    assert all(r["sim_s"] == pytest.approx(0.5, abs=0.05) for r in res["slices"])
    assert res["ratio_with_over_without"] > 0
    assert res["frame_bytes"] > 500


def test_bench_view_needs_two_slices(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        cli.main(["bench", "view", "--slices", "1"])
    assert exit_.value.code == 2
    assert "--slices" in capsys.readouterr().err
