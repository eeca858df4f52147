"""The Monte Carlo study's rows: one per run, its inputs and metrics, in
runs.csv (and runs.parquet when pyarrow is importable)."""

import csv
import io
from pathlib import Path

from studies.engine.run_store import WriteAtomically

__all__ = [
    "TIMING_COLUMNS",
    "WriteRows",
]

#: Columns whose values depend on the machine, not on the inputs.
TIMING_COLUMNS = ("wall_seconds", "cpu_seconds", "engine_wall_seconds")


def _Columns(rows: list[dict]) -> list[str]:
    columns = []
    for row in rows:
        for key in row:
            if key not in columns:
                columns.append(key)
    return columns


def WriteRows(folder: Path, rows: list[dict]) -> list[Path]:
    """runs.csv (empty cells for None) and, if pyarrow is importable,
    runs.parquet."""
    columns = _Columns(rows)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in columns})
    paths = [WriteAtomically(folder / "runs.csv", buffer.getvalue().encode())]
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        return paths
    table = pyarrow.Table.from_pylist([{k: r.get(k) for k in columns} for r in rows])
    sink = pyarrow.BufferOutputStream()
    pyarrow.parquet.write_table(table, sink)
    paths.append(WriteAtomically(folder / "runs.parquet", sink.getvalue().to_pybytes()))
    return paths
