"""Reading and writing run logs: CSV by default, Parquet on request, both through pyarrow.

Owns the on-disk form of a log table (one row per plant step, one column per
signal) and nothing else: which columns a log has belongs to the simulation,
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

__all__ = ["write_log", "read_log"]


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


def read_log(path):
    """Read a log written by :func:`write_log` (or any CSV with a header row) into a DataFrame."""
    path = Path(path)
    if path.suffix == ".parquet":
        return papq.read_table(path).to_pandas()
    table = pacsv.read_csv(path)
    # a column with no value written (all nan: e.g. an effectiveness the plant could not say) is read as
    # pyarrow's null type; it was a float column
    fields = [pa.field(f.name, pa.float64()) if pa.types.is_null(f.type) else f for f in table.schema]
    return table.cast(pa.schema(fields)).to_pandas()
