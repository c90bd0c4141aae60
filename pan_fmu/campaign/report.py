"""The campaign's summary report: distributions per allocator, a figure, the worst cases.

Everything here is computed from the rows of ``summary.csv`` sorted by ``run_id``, so a campaign
that was interrupted and resumed reports exactly what a campaign run straight through reports.
"""

from __future__ import annotations

import shlex
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pan_fmu.extras import require
from pan_fmu.tables import markdown_table

REPORT = "report.md"
FIGURE = "distributions.png"
QUANTILES = (0.5, 0.9)


@dataclass(frozen=True)
class Headline:
    """A metric of the report: its ``summary.csv`` column, its label, and its unit."""

    column: str
    label: str
    unit: str


def _values(rows: Sequence[dict[str, str]], allocator: str, column: str) -> np.ndarray:
    vals = [float(r[column]) for r in rows
            if r["allocator"] == allocator and r["status"] == "ok" and r.get(column, "") != ""]
    return np.array(vals, dtype=float)


def allocators_of(rows: Sequence[dict[str, str]]) -> list[str]:
    """Allocators in order of first appearance."""
    return list(dict.fromkeys(r["allocator"] for r in rows))


def _stats(values: np.ndarray) -> str:
    """``median / p90 / max`` of ``values`` (order statistics: an ``inf`` stays ``inf``)."""
    if values.size == 0:
        return "-"
    q = np.quantile(values, QUANTILES, method="inverted_cdf")
    return " / ".join(f"{x:.4g}" for x in (*q, values.max()))


def distribution_table(rows: Sequence[dict[str, str]], headlines: Sequence[Headline]) -> str:
    """Markdown table: per metric (rows) and allocator (columns), median / p90 / max of the ok
    runs; the first rows count the runs and the failed runs.

    Examples
    --------
    >>> rows = [{"allocator": "pan", "status": "ok", "iae": "1.0"},
    ...         {"allocator": "pan", "status": "ok", "iae": "3.0"},
    ...         {"allocator": "pan", "status": "failed", "iae": ""}]
    >>> print(distribution_table(rows, [Headline("iae", "IAE", "m s")]))
    | metric | pan |
    |---|---:|
    | runs | 3 |
    | failed | 1 |
    | IAE [m s] | 1 / 3 / 3 |
    """
    allocs = allocators_of(rows)
    mine = {a: [r for r in rows if r["allocator"] == a] for a in allocs}
    cells = [["runs", *(len(mine[a]) for a in allocs)],
             ["failed", *(sum(r["status"] != "ok" for r in mine[a]) for a in allocs)]]
    cells += [[f"{h.label} [{h.unit}]", *(_stats(_values(rows, a, h.column)) for a in allocs)]
              for h in headlines]
    return markdown_table(["metric", *allocs], cells, "l" + "r" * len(allocs))


def paired_table(rows: Sequence[dict[str, str]], headlines: Sequence[Headline]) -> str:
    """Markdown table: per metric, in how many cases each allocator has the strictly lowest
    value, over the cases where every allocator's run is ok (ties count for none).

    Examples
    --------
    >>> rows = [{"case": "0", "allocator": "pan", "status": "ok", "iae": "1"},
    ...         {"case": "0", "allocator": "qp", "status": "ok", "iae": "2"},
    ...         {"case": "1", "allocator": "pan", "status": "ok", "iae": "3"},
    ...         {"case": "1", "allocator": "qp", "status": "ok", "iae": "3"}]
    >>> print(paired_table(rows, [Headline("iae", "IAE", "s")]))
    | lowest in (of 2 cases) | pan | qp |
    |---|---:|---:|
    | IAE | 1 | 0 |
    """
    allocs = allocators_of(rows)
    cases: dict[str, dict[str, dict[str, str]]] = {}
    for r in rows:
        cases.setdefault(r["case"], {})[r["allocator"]] = r
    complete = [c for c in cases.values()
                if len(c) == len(allocs) and all(r["status"] == "ok" for r in c.values())]
    cells = []
    for h in headlines:
        wins = dict.fromkeys(allocs, 0)
        for case in complete:
            values = {a: float(case[a][h.column]) for a in allocs}
            best = min(values.values())
            leaders = [a for a, v in values.items() if v == best]
            if len(leaders) == 1:
                wins[leaders[0]] += 1
        cells.append([h.label, *(wins[a] for a in allocs)])
    return markdown_table([f"lowest in (of {len(complete)} cases)", *allocs], cells,
                          "l" + "r" * len(allocs))


def reproduce_command(row: dict[str, str], stop_time: float, algorithm: str, adaptive: bool,
                      excitation: float | None, estimator: str = "paper",
                      bias_frame: str = "body") -> str:
    """The ``pan-fmu run`` command line that repeats one run of the campaign.

    Examples
    --------
    >>> row = {"run_id": "00003-pan", "scenario": "vessel", "allocator": "pan", "seed": "7",
    ...        "faults": "2:effectiveness:0@61.3", "reference": ""}
    >>> reproduce_command(row, 557.0, "gauss-seidel", True, None)
    'pan-fmu run vessel --allocator pan --seed 7 --stop-time 557 --algorithm gauss-seidel \
--fault 2:effectiveness:0@61.3 --out out/00003-pan'
    """
    args = ["pan-fmu", "run", row["scenario"], "--allocator", row["allocator"],
            "--seed", row["seed"], "--stop-time", f"{stop_time:g}", "--algorithm", algorithm]
    if not adaptive:
        args.append("--no-adapt")
    if estimator != "paper":
        args += ["--estimator", estimator]
    if bias_frame != "body":
        args += ["--bias-frame", bias_frame]
    if excitation is not None:
        args += ["--excitation", f"{excitation:g}"]
    tokens = row["faults"].split()
    for token in tokens:
        args += ["--fault", token]
    if not tokens:
        args.append("--no-faults")
    for token in row["reference"].split():
        args += ["--reference", token]
    args += ["--out", f"out/{row['run_id']}"]
    return shlex.join(args)


def worst_cases(rows: Sequence[dict[str, str]], headline: Headline,
                count: int = 3) -> list[dict[str, str]]:
    """The ``count`` ok runs with the largest value (> 0) of ``headline``, worst first."""
    ok = [r for r in rows if r["status"] == "ok" and r.get(headline.column, "") != ""
          and float(r[headline.column]) > 0]
    return sorted(ok, key=lambda r: (-float(r[headline.column]), r["run_id"]))[:count]


def plot_distributions(rows: Sequence[dict[str, str]], headlines: Sequence[Headline],
                       path: str | Path) -> Path:
    """Box plots of each headline metric per allocator, saved as a PNG; return its path.

    Infinite values (faults never recovered from) are left out of the boxes and counted under
    the allocator's name.
    """
    matplotlib = require("matplotlib", "drawing the campaign's figure")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    allocs = allocators_of(rows)
    ncols = min(3, len(headlines))
    nrows = -(-len(headlines) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.3 * nrows), squeeze=False)
    for ax in axes.flat[len(headlines):]:
        ax.set_visible(False)
    for ax, h in zip(axes.flat, headlines, strict=False):
        data = [_values(rows, a, h.column) for a in allocs]
        finite = [d[np.isfinite(d)] for d in data]
        labels = [a + (f"\n{d.size - f.size} inf" if d.size > f.size else "")
                  for a, d, f in zip(allocs, data, finite, strict=True)]
        ax.boxplot([f if f.size else [0.0] for f in finite], tick_labels=labels)
        ax.set_title(h.label, fontsize=10)
        ax.set_ylabel(h.unit)
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{len(rows)} runs: distribution over the ok runs, per allocator")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_report(rows: Sequence[dict[str, str]], headlines: Sequence[Headline], out_dir: Path,
                 title: str, rerun: dict[str, object]) -> Path:
    """Write ``report.md`` and the figure into ``out_dir``; return the report's path.

    Parameters
    ----------
    rows : sequence of dict
        The rows of ``summary.csv``, sorted by ``run_id``.
    headlines : sequence of Headline
        The metrics to report.
    out_dir : Path
    title : str
        First line of the report.
    rerun : dict
        ``stop_time``, ``algorithm``, ``adaptive``, ``excitation``, ``estimator``, ``bias_frame``
        of the campaign, for the reproducing command lines.

    Returns
    -------
    Path
    """
    plot_distributions(rows, headlines, out_dir / FIGURE)
    failed = [r for r in rows if r["status"] != "ok"]
    parts = [f"# {title}", "",
             f"{len(rows)} runs, {len(rows) - len(failed)} ok, {len(failed)} failed. Each cell: "
             "median / p90 / max over the ok runs of that allocator; a time of `inf` is a "
             "fault never recovered from (never identified) before the end of its window.", "",
             distribution_table(rows, headlines), "",
             "Paired by case (every allocator ran the same faults, seed and reference):", "",
             paired_table(rows, headlines), "", f"![distributions]({FIGURE})", "",
             "## Worst cases", ""]
    for h in headlines:
        parts.append(f"### {h.label}")
        worst = worst_cases(rows, h)
        parts += [] if worst else ["none above 0"]
        parts += [f"- `{r['run_id']}`: {float(r[h.column]):.4g} {h.unit}, faults "
                  f"`{r['faults'] or 'none'}`\n  `{reproduce_command(r, **rerun)}`"
                  for r in worst]
        parts.append("")
    parts += ["## Failed runs", ""]
    parts += [f"- `{r['run_id']}` ({r['status']}): {r['error']}\n  "
              f"`{reproduce_command(r, **rerun)}`" for r in failed] or ["none"]
    path = out_dir / REPORT
    path.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return path
