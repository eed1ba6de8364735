"""The data-driven families on every canonical compressor map (issue 25): the 18 maps asserted by name, each
fit's convergence and its in-map pressure-ratio and efficiency RMS against
tests/expected/every_map_compressor.json (ceiling 1.2 x measured), so that tuning MLS, hybrid or the MLP to
GT35V shows up on the other 17 maps. The Model I network ``mlp_model1`` is guarded on GT35V only
(tests/compressor/test_mlp.py, tests/cli/test_cli_compare.py)."""

from __future__ import annotations

import every_map
import numpy as np


def check_rows(rows: dict, families) -> None:
    names = every_map.map_names()
    lines = [""]
    for fam in families:
        assert list(rows[fam]) == names, fam
        for k, r in rows[fam].items():
            assert np.isfinite(r["ratio_rms_pct"]), (fam, k)
            lines.append(f"{fam:7s} {k:52s} conv {r['converged']!s:5s} Pi rms {r['ratio_rms_pct']:7.3f} %  "
                         f"eta rms {r['eff_rms_pts'] if r['eff_rms_pts'] is None else round(r['eff_rms_pts'], 3)}")
    print("\n".join(lines))
    bad = [b for fam in families for b in every_map.mismatches(fam, rows[fam])]
    assert not bad, "\n".join(bad)


def test_mls_and_hybrid_on_every_canonical_compressor_map():
    check_rows(every_map.data_driven_rows(), every_map.DATA_DRIVEN)


def test_mlp_on_every_canonical_compressor_map():
    """The MLP with its default 384-start multistart (measured: ~90 s for the 18 maps on one core)."""
    check_rows(every_map.mlp_rows(), every_map.MLP)
