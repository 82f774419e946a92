"""Reading a trial.rrd back (Rerun's own `rerun.chunk.RrdReader`; it also reads a file whose
writer died before the footer)."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def rrd_rows(path: Path | str) -> dict[str, dict[str, Any]]:
    """Per entity path: the number of rows logged, whether static, the timelines and the
    component columns."""
    from rerun.chunk import RrdReader

    out: dict[str, dict[str, Any]] = {}
    for chunk in RrdReader(str(path)).stream():
        entry = out.setdefault(chunk.entity_path, {"rows": 0, "static": True, "timelines": set(), "columns": set()})
        entry["rows"] += chunk.num_rows
        entry["static"] = entry["static"] and chunk.is_static
        entry["timelines"] |= set(chunk.timeline_names)
        batch = chunk.to_record_batch()
        entry["columns"] |= {n for n in batch.schema.names if ":" in n}
    return out


def rrd_column(path: Path | str, entity: str, column: str, timeline: str = "step") -> list[tuple[Any, Any]]:
    """(time on `timeline`, value) of one component column of one entity, in time order."""
    from rerun.chunk import RrdReader

    rows: list[tuple[Any, Any]] = []
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        if column not in batch.schema.names:
            continue
        times = batch.column(timeline).to_pylist() if timeline in batch.schema.names else [None] * batch.num_rows
        values = batch.column(column).to_pylist()
        rows += [(t, v) for t, v in zip(times, values) if v is not None]
    return sorted(rows, key=lambda r: (r[0] is None, r[0]))
