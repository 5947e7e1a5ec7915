import importlib.util
import json
from pathlib import Path

import pytest

from hexotica import cli
from hexotica.bench.walk import is_compiled, package_parent


def test_bench_walk_prints_every_variant_and_the_checks_and_writes_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if is_compiled(package_parent()):
        pytest.skip("the benchmark runs from a pure install (it refuses the compiled one)")
    out = tmp_path / "walk.json"
    argv = ["bench", "walk", "--seconds", "2", "--runs", "1", "--profile-seconds", "0.5",
            "--json", str(out)]
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    for name in ("reference", "+plant", "+ticks", "+callbacks", "pure"):
        assert f"\n{name} " in printed
    assert "where a simulated second goes" in printed
    doc = json.loads(out.read_text())
    rows = {row["variant"]: row for row in doc["variants"]}
    assert {"reference", "+plant", "+ticks", "+callbacks", "pure"} <= set(rows)
    assert all(row["x_real_time_best"] > 0 and row["us_per_sim_pd_tick"] > 0
               for row in rows.values())
    checks = {c["check"]: c["ok"] for c in doc["checks"]}
    assert checks["fast plant = reference plant, bit for bit (reference vs +plant)"] is True
    assert checks["every run of a variant walks the same walk (same seed)"] is True
    assert checks["loop core = asyncio's iteration, bit for bit (+callbacks vs pure)"] is True
    assert rows["pure"]["loop_core"]
    assert not rows["+callbacks"]["loop_core"]
    assert sum(doc["profile"]["share"].values()) == pytest.approx(1.0, abs=1e-3)
    assert doc["repr"]["short_chars"] < 200 < doc["repr"]["generated_chars"]
    if importlib.util.find_spec("mujoco") is not None:  # the physics row, beside pure
        assert "\nphysics " in printed
        assert rows["physics"]["plant"] == "mujoco"
        assert not rows["physics"]["failures"]
        assert rows["physics"]["digests"] != rows["pure"]["digests"]
        assert doc["physics_cost_over_pure"] > 0
        assert "physics: a MuJoCo walk costs" in printed


def test_bench_walk_runs_a_relative_compiled_dir_compiled(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = package_parent()
    if is_compiled(root) or not is_compiled(root / "build" / "compiled"):
        pytest.skip("needs a pure install beside its compiled build (python "
                    "benchmarks/build_compiled.py build/compiled)")
    monkeypatch.chdir(root)
    out = tmp_path / "walk.json"
    argv = ["bench", "walk", "--compiled", "build/compiled", "--seconds", "1", "--runs", "1",
            "--profile-seconds", "0", "--json", str(out)]
    cli.main(argv)
    capsys.readouterr()
    rows = {row["variant"]: row for row in json.loads(out.read_text())["variants"]}
    assert rows["compiled"]["compiled"] is True
    assert rows["compiled"]["digests"] == rows["pure"]["digests"]


def test_bench_walk_refuses_a_compiled_dir_without_a_build(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["bench", "walk", "--compiled", str(tmp_path), "--json", str(tmp_path / "w.json")]
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    assert exit_.value.code == 2
    assert "--compiled" in capsys.readouterr().err
