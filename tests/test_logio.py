"""Logs on disk: pyarrow's CSV and Parquet round-trip every double exactly, and a run's files are stable.

Oracles: the written numbers read back by pandas' own CSV parser (a second implementation) are
bit-identical to the DataFrame written (inf, -inf, nan, subnormals and the extremes of float64
included); the same run written twice gives the same bytes (determinism).
"""
import numpy as np
import pandas as pd
import pytest

from flightmfsmc.logio import read_log, write_log


def _frame():
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.standard_normal(500) * 10.0 ** rng.integers(-300, 300, 500),
                        [np.inf, -np.inf, np.nan, 5e-324, -0.0, 0.1, 1.7976931348623157e308, 2.2250738585072014e-308]])
    return pd.DataFrame({"t_s": np.arange(x.size) * 1e-3, "x_nd": x, "k": np.arange(x.size),
                         "none_nd": np.full(x.size, np.nan)})


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_round_trip_is_exact(tmp_path, suffix):
    df = _frame()
    path = write_log(df, tmp_path / f"log{suffix}")
    for back in (read_log(path), pd.read_csv(path) if suffix == ".csv" else pd.read_parquet(path)):
        assert list(back.columns) == list(df.columns)
        a, b = df["x_nd"].to_numpy(), back["x_nd"].to_numpy()
        # bitwise equality (nan equal to nan; -0.0 kept distinct from 0.0)
        assert np.array_equal(a.view(np.int64)[~np.isnan(a)], b.view(np.int64)[~np.isnan(b)])
        assert np.array_equal(np.isnan(a), np.isnan(b))
        assert np.array_equal(back["k"].to_numpy(), df["k"].to_numpy())
        # a column with no finite value (e.g. a gain the plant could not say) comes back as floats
        assert back["none_nd"].dtype == np.float64 and back["none_nd"].isna().all()


def test_csv_floats_are_written_in_their_shortest_form(tmp_path):
    """0.1 is written as 0.1, not 0.10000000000000001 (what %.17g writes): the file stays readable."""
    path = write_log(pd.DataFrame({"a_nd": [0.1, 1e-3, 2.5]}), tmp_path / "log.csv")
    assert path.read_text().splitlines()[1:] == ["0.1", "0.001", "2.5"]


def test_the_same_run_writes_the_same_bytes(tmp_path):
    from conftest import THESIS
    from flightmfsmc.runner import run_scenario

    for d in ("a", "b"):
        run_scenario(THESIS / "3_3_4_roll.toml", ["run.t_final_s=0.3"], out_dir=tmp_path / d, figures=False)
    assert (tmp_path / "a" / "log.csv").read_bytes() == (tmp_path / "b" / "log.csv").read_bytes()
