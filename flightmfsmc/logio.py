"""Reading and writing run logs: CSV by default, Parquet on request, both through pyarrow.

Owns the on-disk form of a log table (one row per plant step, one column per
signal), written whole (:func:`write_log`) or a chunk at a time
(:class:`LogWriter`, the same bytes), and nothing else: which columns a log has belongs to the simulation,
what a run directory holds to :mod:`flightmfsmc.runner`.  CSV is written by
pyarrow's writer, which prints every float in its shortest form that reads
back to the same double (so a written log round-trips bit for bit, and the
same run writes the same bytes) and is about 15x faster than
``DataFrame.to_csv`` with ``%.17g``.
"""
from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as papq

__all__ = ["write_log", "LogWriter", "read_log", "iter_log"]


def write_log(df, path):
    """Write ``df`` to ``path``; the suffix chooses the format (``.parquet``, else CSV).

    Parameters
    ----------
    df : pandas.DataFrame
        The log; its index is not written.
    path : str or pathlib.Path
        Destination file.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    path = Path(path)
    table = pa.Table.from_pandas(df, preserve_index=False)
    try:
        if path.suffix == ".parquet":
            papq.write_table(table, path)
        else:
            pacsv.write_csv(table, path)
    except OSError as exc:        # pyarrow's errors (a full disk) do not always carry the file: give it
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
    return path


class LogWriter:
    """Write a log a chunk at a time: the file holds every chunk written so far.

    The CSV written from chunks is byte for byte the file :func:`write_log`
    writes from their concatenation (one header, the same number format);
    Parquet gets one row group per chunk.

    Parameters
    ----------
    path : str or pathlib.Path
        Destination file; the suffix chooses the format (``.parquet``, else CSV).

    Notes
    -----
    The file is opened by the first :meth:`write` (whose DataFrame fixes the
    columns and their types) and must be closed by :meth:`close` (or a
    ``with`` block); a CSV is complete after every chunk, a Parquet file only
    after :meth:`close`.
    """

    def __init__(self, path):
        self.path = Path(path)
        self._writer = None
        self._schema = None
        self.rows = 0

    def write(self, df):
        """Append the rows of ``df`` (same columns as the first chunk)."""
        try:
            if self._writer is None:
                table = pa.Table.from_pandas(df, preserve_index=False)
                self._schema = table.schema
                self._writer = (papq.ParquetWriter(self.path, self._schema) if self.path.suffix == ".parquet"
                                else pacsv.CSVWriter(self.path, self._schema))
            else:
                table = pa.Table.from_pandas(df, schema=self._schema, preserve_index=False)
            self._writer.write_table(table)
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror or str(exc), str(self.path)) from None
        self.rows += len(df)

    def close(self):
        """Finish the file (idempotent)."""
        if self._writer is not None:
            try:
                self._writer.close()
            except OSError as exc:
                raise OSError(exc.errno, exc.strerror or str(exc), str(self.path)) from None
            self._writer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def iter_log(path, columns=None, block_bytes=1 << 24):
    """The log at ``path`` as DataFrames of consecutive rows, read a block at a time (bounded memory).

    Parameters
    ----------
    path : str or pathlib.Path
        A log written by :func:`write_log` or :class:`LogWriter`.
    columns : sequence of str, optional
        Only these columns.
    block_bytes : int
        About how many bytes of the file one CSV block holds (Parquet: a row group).

    Yields
    ------
    pandas.DataFrame
    """
    path = Path(path)
    if path.suffix == ".parquet":
        f = papq.ParquetFile(path)
        for i in range(f.num_row_groups):
            yield _floats(f.read_row_group(i, columns=columns)).to_pandas()
        return
    conv = pacsv.ConvertOptions(include_columns=list(columns)) if columns is not None else None
    reader = pacsv.open_csv(path, read_options=pacsv.ReadOptions(block_size=block_bytes), convert_options=conv)
    for batch in reader:
        yield _floats(pa.Table.from_batches([batch])).to_pandas()


def _floats(table):
    # a column with no value written (all nan: e.g. an effectiveness the plant could not say) is read as
    # pyarrow's null type; it was a float column
    fields = [pa.field(f.name, pa.float64()) if pa.types.is_null(f.type) else f for f in table.schema]
    return table.cast(pa.schema(fields))


def read_log(path):
    """Read a log written by :func:`write_log` (or any CSV with a header row) into a DataFrame."""
    path = Path(path)
    if path.suffix == ".parquet":
        return papq.read_table(path).to_pandas()
    return _floats(pacsv.read_csv(path)).to_pandas()
