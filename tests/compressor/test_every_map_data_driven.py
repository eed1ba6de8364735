"""The data-driven families on every canonical compressor map (issue 25): the 18 maps asserted by name, each
fit's convergence and its in-map pressure-ratio and efficiency RMS against
tests/expected/every_map_compressor.json (ceiling 1.2 x measured), so that tuning MLS or hybrid to GT35V shows
up on the other 17 maps. The MLP families are guarded on GT35V only (tests/compressor/test_mlp.py,
tests/cli/test_cli_compare.py): their multistart is too expensive for 18 maps in the suite."""

from __future__ import annotations

import every_map
import numpy as np


def test_mls_and_hybrid_on_every_canonical_compressor_map():
    names = every_map.map_names()
    rows = every_map.data_driven_rows()
    lines = [""]
    for fam in every_map.DATA_DRIVEN:
        assert list(rows[fam]) == names, fam
        for k, r in rows[fam].items():
            assert np.isfinite(r["ratio_rms_pct"]), (fam, k)
            lines.append(f"{fam:7s} {k:52s} conv {r['converged']!s:5s} Pi rms {r['ratio_rms_pct']:7.3f} %  "
                         f"eta rms {r['eff_rms_pts'] if r['eff_rms_pts'] is None else round(r['eff_rms_pts'], 3)}")
    print("\n".join(lines))
    bad = [b for fam in every_map.DATA_DRIVEN for b in every_map.mismatches(fam, rows[fam])]
    assert not bad, "\n".join(bad)
