"""The jitter benchmark's table, target checks and plot (kept apart from the measuring code)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.console import Console
from rich.table import Table

if TYPE_CHECKING:
    from hexotica.bench._jitter_samples import Result

#: issue 3's targets for hexotica-precise at 1 kHz, checked against figures of the same run
TARGET_P50_US = 20.0
TARGET_CPU_PCT = 25.0
#: virtual time: simulated ticks of an empty 1 kHz task per wall second
VIRTUAL_TARGET_TICKS_PER_S = 100_000

#: lateness below this is drawn at it: a log axis has no zero (the hybrid wait often hits 0.x us)
PLOT_FLOOR_US = 0.1


_VERDICT = {True: "[green]met[/]", False: "[red]MISSED[/]", None: "[yellow]n/a[/]"}


def _fmt(value: float | int | None, digits: int = 1) -> str:
    if value is None:
        return "-"
    if isinstance(value, int):
        return f"{value:,}"
    return f"{value:,.{digits}f}"


def _note(row: dict[str, Any]) -> str:
    parts = [row["note"]] if row["note"] else []
    if row.get("early_pct"):
        parts.append(f"{row['early_pct']:g}% woke early")
    return "; ".join(parts)


def print_report(console: Console, doc: dict[str, Any]) -> dict[str, Any]:
    """Print the tables and the target checks; return the checks (for the JSON)."""
    rate = doc["rate_hz"]
    title = f"lateness at {rate:g} Hz, {doc['seconds']:g} s per strategy"
    if sched := doc.get("schedule"):
        title += f" in {sched['slices']} interleaved slices of {sched['slice_s']:.3g} s"
    title += f", {doc['scheduler']} (us)"
    table = Table(title=title)
    for col in ("strategy", "p50", "p99", "p99.9", "max", "drift", "missed", "CPU %", "note"):
        table.add_column(col, justify="left" if col in ("strategy", "note") else "right")
    rows = {row["name"]: row for row in doc["strategies"]}
    for row in doc["strategies"]:
        table.add_row(
            row["name"],
            _fmt(row["p50_us"]),
            _fmt(row["p99_us"]),
            _fmt(row["p999_us"]),
            _fmt(row["max_us"]),
            _fmt(row["drift_us"]),
            _fmt(row["missed"]),
            _fmt(row["cpu_pct"]),
            _note(row),
        )
    console.print(table)
    targets = _check_targets(rows, 1e6 / rate)
    for name, check in targets.items():
        console.print(
            f"hexotica-precise {name}: {_fmt(check['value'])} vs {_fmt(check['limit'])} "
            f"-> {_VERDICT[check['ok']]}"
        )
    precise = rows.get("hexotica-precise")
    for peer, q in (("absolute-default-loop", "p50_us"), ("cyclictest", "p99_us")):
        if precise and peer in rows and precise[q] > 0:
            ratio = rows[peer][q] / precise[q]
            console.print(f"headline: {q[:3]} {peer} / hexotica-precise = {ratio:.2f}x")
    if doc["virtual_time"]:
        targets[f"virtual ticks_per_s >= {VIRTUAL_TARGET_TICKS_PER_S}"] = _print_virtual(
            console, doc["virtual_time"]
        )
    return targets


def _check_targets(rows: dict[str, dict[str, Any]], period_us: float) -> dict[str, Any]:
    precise = rows.get("hexotica-precise")
    if precise is None:
        return {}
    cyclic = rows.get("cyclictest")
    cyclic_p99 = None if cyclic is None else cyclic["p99_us"]

    def check(value: float, limit: float | None) -> dict[str, Any]:
        return {"value": value, "limit": limit, "ok": None if limit is None else value <= limit}

    return {
        f"p50_us <= {TARGET_P50_US:g}": check(precise["p50_us"], TARGET_P50_US),
        "p99_us <= cyclictest p99_us": check(precise["p99_us"], cyclic_p99),
        "|drift_us| <= one period": check(abs(precise["drift_us"]), period_us),
        f"cpu_pct <= {TARGET_CPU_PCT:g}": check(precise["cpu_pct"], TARGET_CPU_PCT),
    }


def _print_virtual(console: Console, rows: list[dict[str, Any]]) -> dict[str, Any]:
    peer = rows[0]["ticks_per_s"]
    table = Table(title="virtual time: empty 1 kHz task, simulated ticks per wall second")
    for col in ("step", "ticks", "wall s", "ticks/s", "us/tick", "vs peer"):
        table.add_column(col, justify="left" if col == "step" else "right")
    for row in rows:
        tps = row["ticks_per_s"]
        table.add_row(
            row["name"],
            _fmt(row["ticks"]),
            _fmt(row["wall_s"], 3),
            _fmt(tps),
            _fmt(1e6 / tps, 2),
            f"{tps / peer:.2f}x",
        )
    console.print(table)
    callable_row = next(r for r in rows if r["name"].endswith("callable step"))
    ok = callable_row["ticks_per_s"] >= VIRTUAL_TARGET_TICKS_PER_S
    console.print(
        f"virtual time, callable step: {_fmt(callable_row['ticks_per_s'])} ticks/s vs "
        f"{_fmt(VIRTUAL_TARGET_TICKS_PER_S)} -> {_VERDICT[ok]}"
    )
    return {
        "value": callable_row["ticks_per_s"],
        "limit": VIRTUAL_TARGET_TICKS_PER_S,
        "ok": ok,
        "at_least": True,
    }


def write_plot(
    path: Path, results: list[Result], rate: float, seconds: float, slices: int = 1
) -> None:
    """Lateness CDF per strategy (log x), and its tail (1 - CDF, log-log), as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (cdf_ax, tail_ax) = plt.subplots(1, 2, figsize=(13, 5), constrained_layout=True)
    for r in results:
        x = np.sort(np.maximum(r.lateness * 1e6, PLOT_FLOOR_US))
        y = np.arange(1, x.size + 1) / x.size
        (line,) = cdf_ax.step(x, y, where="post", label=r.name, linewidth=1.4)
        tail = 1.0 - y + 1.0 / x.size  # the last sample stays visible on a log axis
        tail_ax.step(x, tail, where="post", color=line.get_color(), linewidth=1.4)
    cdf_ax.axvline(20, color="grey", linestyle=":", linewidth=1)
    cdf_ax.text(22, 0.5, "20 us target (p50)", color="grey", rotation=90, va="center")
    cdf_ax.set(
        xscale="log",
        xlabel=f"lateness (us, log; early or < {PLOT_FLOOR_US:g} us drawn at {PLOT_FLOOR_US:g})",
        ylabel="fraction of ticks <= x",
        ylim=(0, 1.01),
        title="lateness CDF",
    )
    tail_ax.set(
        xscale="log",
        yscale="log",
        xlabel="lateness (us, log)",
        ylabel="fraction of ticks later than x",
        title="tail (1 - CDF)",
    )
    for ax in (cdf_ax, tail_ax):
        ax.grid(True, which="both", alpha=0.3)
    tail_ax.legend(handles=cdf_ax.get_lines()[: len(results)], loc="lower left", fontsize=8)
    how = "one run" if slices == 1 else f"{slices} interleaved slices each, one run"
    fig.suptitle(f"hexotica bench jitter: {rate:g} Hz, {seconds:g} s per strategy, {how}")
    fig.savefig(path, dpi=110)
    plt.close(fig)
