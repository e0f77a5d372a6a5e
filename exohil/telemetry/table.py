"""The per-tick table of a run: Parquet files in the run folder, one row per tick.

:class:`TickTableSink` is a :class:`~exohil.telemetry.process.BatchSink`: it takes the
analysis table every dashboard batch carries (:attr:`~exohil.telemetry.columns.Batch.table`,
columns :data:`~exohil.telemetry.columns.TABLE_COLUMNS`, units in their names, plus ``run``,
the run folder's name) and writes it with pyarrow, on the telemetry worker, never on the loop.

A Parquet file is readable only once its footer is written, so the table is a folder,
``ticks/``, of complete files: each batch (half a second of ticks) becomes a file of its own,
written under a hidden name and renamed when complete, so a daemon killed at any moment
leaves a folder readable up to the last batch. Every ``compact_parts`` files are merged into
one as the run goes (the folder stays small over hours), and at the end of the run everything
is merged into ``ticks/ticks.parquet``. pandas (``pd.read_parquet("RUN/ticks")``), polars and
DuckDB (``read_parquet('runs/*/ticks/*.parquet')``) read the folder as one table; a file
merge interrupted by a kill can leave its rows twice, which :func:`read_ticks` (``exohil
export``) drops.

Plain pyarrow: it writes Parquet and Arrow schemas with column descriptions, and every
analysis tool reads them; no table format of our own.
"""

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from exohil.telemetry.columns import TABLE_COLUMNS, Batch, TickTable
from exohil.telemetry.sinks import TelemetryError

log = logging.getLogger(__name__)

TABLE_DIR = "ticks"
FINAL_NAME = "ticks.parquet"


def _field_type(name: str, values: npt.NDArray[np.generic]) -> pa.DataType:
    if name == "wall_time":
        return pa.timestamp("ns", tz="UTC")
    if values.dtype == object:
        return pa.string()
    return pa.from_numpy_dtype(values.dtype)


def arrow_table(table: TickTable, run: str) -> pa.Table:
    """One batch's analysis table as an Arrow table (``run`` first; column descriptions in
    the schema's field metadata).

    ``wall_time`` becomes a UTC timestamp (null where NaN: an offline run has none).
    """
    n = len(table["tick"])
    arrays: list[pa.Array] = [pa.array([run] * n, type=pa.string())]
    fields = [pa.field("run", pa.string(), metadata={"description": "the run folder's name"})]
    for name, values in table.items():
        kind = _field_type(name, values)
        if name == "wall_time":
            wall = np.asarray(values, dtype=np.float64)
            missing = ~np.isfinite(wall)
            ns = np.round(np.where(missing, 0.0, wall) * 1e9).astype(np.int64)
            array = pa.array(ns, type=kind, mask=missing)
        elif kind == pa.string():
            array = pa.array([str(v) for v in values], type=kind)
        else:
            array = pa.array(values, type=kind)
        arrays.append(array)
        what = TABLE_COLUMNS.get(name, "")
        fields.append(pa.field(name, kind, metadata={"description": what}))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


class TickTableSink:
    """Writes every batch's analysis table into ``<folder>/ticks/`` (see the module docstring).

    Args:
        folder: The run folder.
        run: The ``run`` column's value (default: the folder's name).
        compact_parts: Merge the batch files every this many (bounded file count).

    Raises:
        TelemetryError: the folder cannot be created.
    """

    def __init__(self, folder: Path, run: str | None = None, compact_parts: int = 60) -> None:
        self.path = folder / TABLE_DIR
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise TelemetryError(f"cannot create the tick table folder {self.path}: {exc}") from exc
        self.run = run if run is not None else folder.name
        self.compact_parts = compact_parts
        self.rows = 0
        self._parts: list[Path] = []
        self._merged: list[Path] = []
        self._number = 0
        self._closed = False

    def _next(self, stem: str) -> Path:
        self._number += 1
        return self.path / f"{stem}-{self._number:06d}.parquet"

    def _write(
        self, target: Path, tables: Sequence[pa.Table] | Sequence[Path], packed: bool
    ) -> None:
        """Write ``tables`` (or the files) into ``target`` atomically (a hidden file renamed).

        ``packed``: zstd, dictionaries and statistics (the merged files that stay); else plain
        (a batch's file, merged away soon: a sixth of the time, measured on 500-tick batches).
        """
        hidden = target.with_name(f".{target.name}.tmp")
        writer: pq.ParquetWriter | None = None
        try:
            for item in tables:
                table = pq.read_table(item) if isinstance(item, Path) else item
                if writer is None:
                    writer = pq.ParquetWriter(
                        hidden,
                        table.schema,
                        compression="zstd" if packed else "none",
                        use_dictionary=packed,
                        write_statistics=packed,
                    )
                writer.write_table(table, row_group_size=65536)
        finally:
            if writer is not None:
                writer.close()
        if writer is not None:
            hidden.replace(target)

    def send(self, batch: Batch) -> None:
        """Write the batch's table as one complete file (on the telemetry worker)."""
        if batch.table is None or not len(batch.table.get("tick", ())):
            return
        table = arrow_table(batch.table, self.run)
        part = self._next("part")
        self._write(part, [table], packed=False)
        self._parts.append(part)
        self.rows += table.num_rows
        if len(self._parts) >= self.compact_parts:
            self._compact()

    def _compact(self) -> None:
        parts, self._parts = self._parts, []
        merged = self._next("merged")
        self._write(merged, parts, packed=True)
        self._merged.append(merged)
        for part in parts:
            part.unlink()

    def flush(self) -> None:
        """Nothing to do: every batch is a complete file once :meth:`send` returns."""

    def close(self) -> None:
        """Merge everything into ``ticks/ticks.parquet``; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        files = [*self._merged, *self._parts]
        if not files:
            return
        self._write(self.path / FINAL_NAME, files, packed=True)
        for f in files:
            f.unlink()


def table_files(run: Path) -> list[Path]:
    """The Parquet files of a run folder's tick table (or of a ``ticks/`` folder), in order.

    Raises:
        TelemetryError: there is no tick table there.
    """
    folder = run if run.name == TABLE_DIR else run / TABLE_DIR
    files = sorted(p for p in folder.glob("*.parquet")) if folder.is_dir() else []
    if not files:
        raise TelemetryError(f"{run}: no tick table ({folder}/*.parquet)")
    final = folder / FINAL_NAME
    return [final, *(f for f in files if f != final)] if final in files else files


def read_ticks(run: Path) -> pa.Table:
    """A run's tick table, in tick order, each tick once.

    Raises:
        TelemetryError: there is no tick table, or a file is unreadable.
    """
    try:
        tables = [pq.read_table(f) for f in table_files(run)]
        table = pa.concat_tables(tables, promote_options="default")
    except (OSError, pa.ArrowException) as exc:
        raise TelemetryError(f"{run}: unreadable tick table: {exc}") from exc
    order = pc.sort_indices(table, sort_keys=[("tick", "ascending")])
    table = table.take(order)
    ticks = table.column("tick").to_numpy()
    if len(ticks) > 1:
        keep = np.concatenate(([True], ticks[1:] != ticks[:-1]))
        if not keep.all():
            table = table.filter(pa.array(keep))
    return table


def export_table(table: pa.Table, path: Path) -> None:
    """Write a tick table to ``path``: ``.csv`` (header, one row per tick) or ``.parquet``.

    Raises:
        TelemetryError: another extension, or the file cannot be written.
    """
    try:
        if path.suffix == ".csv":
            import pyarrow.csv as pacsv  # noqa: PLC0415 - only for CSV

            pacsv.write_csv(table, path)
        elif path.suffix == ".parquet":
            pq.write_table(table, path, compression="zstd")
        else:
            raise TelemetryError(f"{path}: export to .csv or .parquet")
    except (OSError, pa.ArrowException) as exc:
        raise TelemetryError(f"cannot write {path}: {exc}") from exc
