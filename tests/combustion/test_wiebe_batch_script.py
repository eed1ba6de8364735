"""identification/wiebe_batch.py: 33 synthetic operating points fitted in one batch, then the stepwise
regression recovers the known forms from the fitted Wiebe parameters."""

from __future__ import annotations

import importlib.util

import pandas as pd
import pytest
from testpaths import REPO


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("wiebe_batch", REPO / "identification" / "wiebe_batch.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_synthetic_identification_recovers_the_regressions(script, tmp_path, capsys):
    assert script.main(["--synthetic", "33", "--target", "burned", "--seed", "0", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "33 fits in one vmapped batch" in text and "| parameter | k1 |" in text
    fits = pd.read_csv(tmp_path / "fits.csv")
    assert len(fits) == 33 and fits["converged"].all() and fits["rmse"].max() < 0.007
    # the fitted parameters match the truth they were generated from
    rms = lambda e: float((e**2).mean() ** 0.5)  # noqa: E731
    assert rms(fits["n"] - fits["n_true"]) < 0.1 and rms(fits["duration"] - fits["duration_true"]) < 1.0
    assert rms(fits["theta_soc"] - fits["theta_s"]) < 0.5
    reg = pd.read_csv(tmp_path / "regression.csv", index_col=0)
    for resp, terms in script.TRUE_TERMS.items():
        row = reg.loc[resp]
        got = {row[f"k{j}_term"] for j in range(2, 6) if f"k{j}_term" in row and isinstance(row[f"k{j}_term"], str)
               and row[f"k{j}_term"]}
        assert got == set(terms) - {"(intercept)"}, (resp, got)
        for j in range(2, 2 + len(got)):
            t = row[f"k{j}_term"]
            assert abs(row[f"k{j}"] - terms[t]) < 4 * row[f"k{j}_se"], (resp, t)
        assert row["R"] > 0.98
    assert (tmp_path / "regression.md").read_text().startswith("# Wiebe identification")
