"""The campaign's durable record: ``DIR/summary.csv``, one row per finished run.

Each row is appended as its run finishes, in one write, flushed and synced, so a campaign killed
at any moment loses at most the row being written; a torn last line (the process died in the
middle of the write) is cut off when the campaign is opened again. ``DIR/campaign.json`` holds the
configuration the rows belong to: resuming with a different configuration is refused rather than
mixing two campaigns in one file.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: parameter columns of every row, then the outcome columns, then the metrics
PARAMETER_COLUMNS = ("run_id", "case", "allocator", "scenario", "faults", "seed", "reference")
OUTCOME_COLUMNS = ("status", "error", "wall_s")
SUMMARY = "summary.csv"
FINGERPRINT = "campaign.json"


def _cut_torn_line(path: Path) -> None:
    """Truncate ``path`` after its last newline (drops a half-written last row)."""
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with path.open("r+b") as fh:
            fh.truncate(data.rfind(b"\n") + 1)


class SummaryStore:
    """Append-only ``summary.csv`` in ``out_dir``, reopened where it stopped.

    Parameters
    ----------
    out_dir : str or Path
        Output folder; created if missing.
    fingerprint : dict
        The campaign's configuration as plain data; must equal the stored one on resume.
    metric_names : sequence of str
        The metric columns, after the parameter and outcome columns.

    Raises
    ------
    ValueError
        If ``out_dir`` already holds another campaign (other configuration or columns).

    Examples
    --------
    >>> import tempfile
    >>> store = SummaryStore(tempfile.mkdtemp(), {"runs": 1}, ["iae"])
    >>> store.append({"run_id": "00000-pan", "status": "ok", "iae": 0.5})
    >>> sorted(store.done)
    ['00000-pan']
    """

    def __init__(self, out_dir: str | Path, fingerprint: dict[str, Any],
                 metric_names: Sequence[str]) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.out_dir / SUMMARY
        self.columns = (*PARAMETER_COLUMNS, *OUTCOME_COLUMNS, *metric_names)
        self._check_fingerprint(fingerprint)
        self.done: dict[str, dict[str, str]] = {row["run_id"]: row for row in self._load()}

    def _check_fingerprint(self, fingerprint: dict[str, Any]) -> None:
        path = self.out_dir / FINGERPRINT
        text = json.dumps(fingerprint, indent=1, sort_keys=True)
        if path.exists() and path.read_text(encoding="utf-8") != text:
            raise ValueError(f"out: {self.out_dir} holds a campaign with another configuration; "
                             "choose another output folder (or delete it) to start this one")
        path.write_text(text, encoding="utf-8")

    def _load(self) -> list[dict[str, str]]:
        if not self.path.exists() or self.path.stat().st_size == 0:
            self.path.write_text(",".join(self.columns) + "\n", encoding="utf-8")
            return []
        _cut_torn_line(self.path)
        with self.path.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            if tuple(reader.fieldnames or ()) != self.columns:
                raise ValueError(f"out: {self.path} has other columns than this campaign; "
                                 "choose another output folder")
            return list(reader)

    def append(self, row: dict[str, Any]) -> None:
        """Write one finished run, durably, and remember it as done."""
        buf = io.StringIO()
        csv.DictWriter(buf, self.columns, restval="", extrasaction="raise",
                       lineterminator="\n").writerow(row)
        with self.path.open("a", encoding="utf-8", newline="") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        self.done[str(row["run_id"])] = {k: _text(row.get(k, "")) for k in self.columns}

    def rows(self) -> list[dict[str, str]]:
        """Return every stored row, sorted by ``run_id`` (order of completion does not matter)."""
        return [self.done[k] for k in sorted(self.done)]


def _text(value: Any) -> str:
    """The text a value has once written to and read back from the CSV."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="").writerow([value])
    return next(csv.reader([buf.getvalue()]))[0]
