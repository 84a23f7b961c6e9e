"""The append-only JSON-lines logs that comparisons and sweeps resume from: one record per
finished row, flushed as it is written."""

from __future__ import annotations

import json
from pathlib import Path


def read_records(path: Path) -> list[dict]:
    """The records (JSON objects, one per line) of a log; a torn line (an interrupted write) or
    a line that is not an object is ignored; no file: none."""
    out: list[dict] = []
    if not Path(path).is_file():
        return out
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict):
            out.append(rec)
    return out


def drop_torn_tail(path: Path) -> None:
    """Cut a last line left incomplete by an interrupted write, so appends start on a new line."""
    path = Path(path)
    if not path.is_file():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)
