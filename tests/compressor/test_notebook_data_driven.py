"""notebooks/data_driven_families.ipynb runs top to bottom (nbclient) and reports what issue 5 asks for."""

from __future__ import annotations

import data_driven_numbers as numbers
from notebook_run import run_notebook
from testpaths import REPO

NOTEBOOK = REPO / "notebooks" / "data_driven_families.ipynb"


def test_data_driven_families_notebook_executes(tmp_path):
    run = run_notebook(NOTEBOOK, tmp_path, timeout=900)
    text = run.text
    for family in ("mls", "mlp", "mlp_model1", "hybrid"):
        assert family in text
    assert "success fraction" in text and "cost quantiles" in text  # the multistart statistics
    assert "interior lines: RMS" in text  # the MLS leave-one-speed-line-out table
    assert "notebook ran in" in text
    assert run.n_images >= 3
    # the study's numbers (docs/families.md renders them from tests/expected/data_driven_gt35v.json): every
    # RMS within 1.2 x the recorded value, the MLP's penalty change within 20 % (data_driven_numbers.RULE)
    got = numbers.parse(text)
    bad = numbers.mismatches(got, numbers.load())
    assert not bad, "\n".join(bad)
