"""The results table of a sweep directory: ``runs.csv`` (or Parquet parts) written as jobs finish, read back.

Owns :class:`Table`: appending rows durably (fsync per write), the repair of a write cut short, the
runs already recorded for a resume, the salvage of a ``runs.csv`` with damaged lines (kept as
``runs.csv.damaged``) and the column types read back, identical from CSV and Parquet.  It knows the
table's columns, not how rows are produced: it must not import the other sweep modules, run a
scenario or aggregate.
"""
from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import pandas as pd

from ..errors import ScenarioError

__all__ = ["FIXED_COLUMNS", "Table"]


FIXED_COLUMNS = ("run", "seed", "status", "reason", "t_stop_s", "engine")


class Table:
    """The incremental results table of a sweep directory (CSV, or Parquet part files with pyarrow).

    Parameters
    ----------
    out_dir : str or Path
    columns : list of str
    fmt : {"csv", "parquet"}
    kinds : dict, optional
        ``{column: "float" | "bool" | "text"}`` (the parameter columns, :attr:`Plan.column_kinds`):
        :meth:`read` returns those columns with that type whatever the file holds, so a CSV table
        (where ``2.0`` is written ``2``) and a Parquet table read back the same.
    """

    def __init__(self, out_dir, columns, fmt, kinds=None):
        self.dir = Path(out_dir)
        self.columns = list(columns)
        self.fmt = fmt
        self.kinds = dict(kinds or {})
        if fmt == "parquet":
            try:
                import pyarrow  # noqa: F401
            except ImportError:
                raise ScenarioError(None, "sweep.format", "pyarrow installed for 'parquet' (or format = 'csv')",
                                    fmt) from None
        self.csv = self.dir / "runs.csv"
        self.parts = self.dir / "runs_parts"

    def clear(self):
        if self.csv.exists():
            self.csv.unlink()
        if self.parts.is_dir():
            for p in [*self.parts.glob("*.parquet"), *self.parts.glob(".part-*.tmp")]:
                p.unlink()

    def repair(self):
        """Drop a partial last line (CSV) or the temporary part file (Parquet) left by an interrupted write."""
        if self.csv.exists():
            data = self.csv.read_bytes()
            if data and not data.endswith(b"\n"):
                self.csv.write_bytes(data[:data.rfind(b"\n") + 1])
        if self.parts.is_dir():
            for p in self.parts.glob(".part-*.tmp"):
                p.unlink()

    def append(self, rows):
        if not rows:
            return
        df = pd.DataFrame(rows).reindex(columns=self.columns)
        if self.fmt == "parquet":
            self.parts.mkdir(parents=True, exist_ok=True)
            first = int(df["run"].min())
            tmp = self.parts / f".part-{first:08d}-{os.getpid()}.tmp"
            for c in df.columns:
                if df[c].dtype == object and pd.api.types.infer_dtype(df[c], skipna=True) in ("mixed", "mixed-integer"):
                    df[c] = df[c].map(_text_cell)   # e.g. values = [2.0, "bad"]: text, as the CSV holds it
            df.to_parquet(tmp, index=False)
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
            tmp.replace(self.parts / f"part-{first:08d}-{len(df):06d}-{time.time_ns()}.parquet")
            return
        header = not self.csv.exists() or self.csv.stat().st_size == 0
        text = df.to_csv(index=False, header=header, float_format="%.17g", lineterminator="\n")
        with open(self.csv, "a", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())

    def read(self):
        if self.fmt == "parquet":
            parts = sorted(self.parts.glob("part-*.parquet")) if self.parts.is_dir() else []
            if not parts:
                return pd.DataFrame(columns=self.columns)
            frames = []
            for p in parts:
                f = pd.read_parquet(p)
                # a column without a value in this part (pyarrow's null type, read as object) must not make the
                # whole column object: it takes its type from the other parts (float NaN if none, as in a CSV)
                frames.append(f[[c for c in f.columns if not (f[c].dtype == object and f[c].isna().all())]])
            df = pd.concat(frames, ignore_index=True).reindex(columns=self.columns)
        else:
            if not self.csv.exists() or self.csv.stat().st_size == 0:
                return pd.DataFrame(columns=self.columns)
            # only an empty cell is missing: a text parameter "nan" or "NA" stays text, as in Parquet, and in a
            # text parameter's column an empty cell is the empty string (Parquet keeps "" too)
            try:
                df = self._read_csv(self.csv)
            except (ValueError, UnicodeDecodeError, pd.errors.ParserError):
                df = self._salvage()
        for c, k in self.kinds.items():
            if c in df and len(df):
                df[c] = df[c].astype(_READ_TYPES[k])
        df = df.drop_duplicates(subset="run", keep="first")
        return df.sort_values("run", kind="stable").reset_index(drop=True)

    def _read_csv(self, source):
        header = pd.read_csv(source, nrows=0).columns
        if hasattr(source, "seek"):
            source.seek(0)
        na = {c: [""] for c in header if self.kinds.get(c) != "text"}
        return pd.read_csv(source, dtype={c: _READ_TYPES[k] for c, k in self.kinds.items()},
                           keep_default_na=False, na_values=na)

    def _salvage(self):
        """``runs.csv`` with damaged lines: keep every line that reads alone, set the file aside, say how many.

        The damaged file is kept as ``runs.csv.damaged``; ``runs.csv`` is rewritten with the good lines, so
        the runs of the dropped lines are run again (a resume is exact: the same seed, the same row).
        """
        import io

        raw = self.csv.read_bytes().split(b"\n")
        head, lines = raw[0], [ln for ln in raw[1:] if ln]
        good, bad = [], []
        for i, ln in enumerate(lines, start=2):
            try:
                one = self._read_csv(io.BytesIO(head + b"\n" + ln + b"\n"))
                if len(one) != 1 or list(one.columns) != list(self.columns):
                    raise ValueError("not one row of the table's columns")
                int(one["run"].iloc[0])          # the run number: what a resume keys on
                good.append(ln)
            except (ValueError, UnicodeDecodeError, pd.errors.ParserError):
                bad.append(i)
        if bad and not good:
            raise ScenarioError(self.csv, None, "a sweep table written by 'flightmfsmc sweep' (no line reads); "
                                "remove it or run without --resume")
        damaged = self.csv.with_name(self.csv.name + ".damaged")
        self.csv.replace(damaged)
        self.csv.write_bytes(head + b"\n" + b"".join(ln + b"\n" for ln in good))
        print(f"flightmfsmc: warning: {self.csv}: {len(bad)} damaged line(s) left out (line "
              + ", ".join(map(str, bad[:10])) + (", ..." if len(bad) > 10 else "") + f"; the file as it was is "
              f"{damaged.name}); their runs are run again", file=sys.stderr)
        return self._read_csv(self.csv)

    def done(self):
        df = self.read()
        return set(int(r) for r in df["run"]) if len(df) else set()


_READ_TYPES = {"float": "float64", "bool": "bool", "text": str}


def _text_cell(v):
    """A cell of a column of mixed types as the text a CSV table holds (missing values stay missing)."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return None
    return str(v)
