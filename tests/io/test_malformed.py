"""Table-driven: each malformed file raises MapValidationError naming the file, the problem, the file
line and the column (where there is one); warnings are reported, not raised."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from jturbo.errors import MapValidationError
from jturbo.io import read_map

META = "# jturbo-map: 1\n# kind: compressor\n# T_ref_K: 298\n# p_ref_Pa: 100000\n"
HEAD = "speed_corr_rpm,mass_flow_corr_kg_s,pressure_ratio,efficiency\n"
# a good body: lines 6..11 of the file (META is lines 1-4, HEAD line 5)
GOOD_ROWS = ["50000,0.05,1.30,0.60", "50000,0.08,1.28,0.70", "50000,0.11,1.20,0.65",
             "80000,0.09,1.90,0.70", "80000,0.14,1.70,0.72", "80000,0.18,1.50,0.66"]


def csv_with(row_index=None, row=None, head=HEAD, meta=META, rows=None):
    rows = list(GOOD_ROWS if rows is None else rows)
    if row_index is not None:
        rows[row_index] = row
    return meta + head + "\n".join(rows) + "\n"


SAE_META = "# jturbo-sae: 1\n# kind: compressor\n# T_ref_K: 298\n# p_ref_Pa: 100000\n"
SAE_ROWS = ["50000 0.05 1.30 0.60", "50000 0.08 1.28 0.70", "", "80000 0.09 1.90 0.70",
            "80000 0.14 1.70 0.72"]


def sae_with(row_index=None, row=None, meta=SAE_META, tail="", rows=None):
    rows = list(SAE_ROWS if rows is None else rows)
    if row_index is not None:
        rows[row_index] = row
    return meta + "\n".join(rows) + "\n" + tail


@dataclass
class Case:
    id: str
    content: str | bytes
    says: tuple[str, ...]            # substrings the message must contain
    line: int | None = None          # expected file line (None: the problem has none)
    column: str | None = None        # expected column (None: not a column problem)
    name: str = "map.csv"
    kwargs: dict = field(default_factory=dict)


CASES = [
    # --- file-level -------------------------------------------------------------------------------
    Case("empty file", "", ("empty",)),
    Case("blank-only file", "\n  \n\t\n", ("empty",)),
    Case("header only", META + HEAD, ("no data rows",), line=5),
    Case("metadata only", META, ("no CSV header",)),
    Case("binary file", b"\x89PNG\r\n\x1a\n\x00\x00", ("binary",), name="map.csv"),
    Case("not UTF-8", META.encode() + b"# name: caf\xe9\n" + HEAD.encode() + b"1,1,1,1\n",
         ("not valid UTF-8",), line=5),
    # --- kind and metadata --------------------------------------------------------------------------
    Case("missing kind", csv_with(meta="# name: x\n"), ("kind is not stated", "# kind: compressor")),
    Case("misspelled kind key", csv_with(meta="# knd: compressor\n"),
         ("kind is not stated", "line 1", "misspelled kind line")),
    Case("unknown kind", csv_with(meta="# kind: compresor\n"), ("unknown kind 'compresor'",
                                                                "did you mean 'compressor'"), line=1),
    Case("kind conflicts with caller", csv_with(), ("says kind 'compressor'", "turbine map was requested"),
         line=2, kwargs={"kind": "turbine"}),
    Case("two kind lines", csv_with(meta=META + "# kind: turbine\n"), ("second 'kind' line", "line 2"),
         line=5),
    Case("non-numeric T_ref", csv_with(meta=META.replace("298", "warm")),
         ("'T_ref_K'", "'warm', not a number", "positive number in K"), line=3),
    Case("negative p_ref", csv_with(meta=META.replace("100000", "-1")), ("'p_ref_Pa' is -1",), line=4),
    Case("unsupported version", csv_with(meta=META.replace("jturbo-map: 1", "jturbo-map: 2")),
         ("unsupported jturbo-map version '2'",), line=1),
    Case("comment after header", csv_with(rows=GOOD_ROWS[:2] + ["# late note"] + GOOD_ROWS[2:]),
         ("'#' line after the CSV header",), line=8),
    # --- columns ------------------------------------------------------------------------------------
    Case("misspelled column", csv_with(head=HEAD.replace("pressure_ratio", "pressure_ration")),
         ("unknown column 'pressure_ration'", "did you mean 'pressure_ratio'"), line=5,
         column="pressure_ration"),
    Case("misspelled flow column", csv_with(head=HEAD.replace("mass_flow_corr_kg_s", "Mass_Flow_Corr_kgs")),
         ("did you mean 'mass_flow_corr_kg_s'",), line=5, column="Mass_Flow_Corr_kgs"),
    Case("turbine column in compressor map", csv_with(head=HEAD.replace("pressure_ratio", "expansion_ratio")),
         ("belongs to turbine maps",), line=5, column="expansion_ratio"),
    Case("missing ratio column", csv_with(head="speed_corr_rpm,mass_flow_corr_kg_s,efficiency\n",
                                          rows=[r.rsplit(",", 2)[0] + "," + r.rsplit(",", 1)[1]
                                                for r in GOOD_ROWS]),
         ("missing ratio column", "pressure_ratio"), line=5),
    Case("duplicated column", csv_with(head=HEAD.replace("efficiency", "pressure_ratio")),
         ("'pressure_ratio' appears twice",), line=5, column="pressure_ratio"),
    Case("two speed columns", csv_with(head="speed_corr_rpm,speed_corr_rel,mass_flow_corr_kg_s,pressure_ratio\n"),
         ("two speed columns",), line=5, column="speed_corr_rel"),
    Case("data where the header should be", csv_with(head=""), ("data, not a CSV header",), line=5),
    Case("empty column name", csv_with(head=HEAD.replace("\n", ",\n")), ("column 5 of the header has no name",),
         line=5),
    # --- rows and cells -----------------------------------------------------------------------------
    Case("ragged row, too few", csv_with(2, "50000,0.11,1.20"), ("row has 3 field(s)", "data row 3"),
         line=8, column="efficiency"),
    Case("ragged row, too many", csv_with(4, "80000,0.14,1.70,0.72,9"), ("row has 5 fields",
                                                                         "data row 5"), line=10),
    Case("semicolons", csv_with(0, "50000;0.05;1.30;0.60"),
         ("row has 1 field(s)", "the header separates fields by ','", "this row by ';'"), line=6,
         column="mass_flow_corr_kg_s"),
    Case("non-numeric cell", csv_with(3, "80000,0.09,abc,0.70"), ("'abc' is not a number", "data row 4"),
         line=9, column="pressure_ratio"),
    Case("empty cell", csv_with(1, "50000,,1.28,0.70"), ("empty cell",), line=7,
         column="mass_flow_corr_kg_s"),
    Case("NaN", csv_with(1, "50000,0.08,1.28,nan"), ("'nan' is not finite",), line=7, column="efficiency"),
    Case("inf", csv_with(5, "80000,inf,1.50,0.66"), ("'inf' is not finite",), line=11,
         column="mass_flow_corr_kg_s"),
    # --- values (jturbo.maps.validate_map with file lines) -------------------------------------------
    Case("pressure ratio zero", csv_with(2, "50000,0.11,0,0.65"), ("out of range", "pressure ratio p_out/p_in > 0"), line=8,
         column="pressure_ratio"),
    Case("pressure ratio negative", csv_with(4, "80000,0.14,-1.7,0.72"), ("-1.7", "pressure ratio p_out/p_in > 0"), line=10,
         column="pressure_ratio"),
    Case("efficiency above 1", csv_with(0, "50000,0.05,1.30,1.2"), ("1.2", "(0, 1]"), line=6,
         column="efficiency"),
    Case("efficiency zero at ratio > 1", csv_with(0, "50000,0.05,1.30,0"), ("(0, 1]",), line=6,
         column="efficiency"),
    Case("negative flow", csv_with(3, "80000,-0.09,1.90,0.70"), ("flow > 0",), line=9,
         column="mass_flow_corr_kg_s"),
    Case("negative speed", csv_with(rows=["-50000,0.05,1.30,0.60", "-50000,0.08,1.28,0.70"]),
         ("speed > 0",), line=6, column="speed_corr_rpm"),
    Case("single-point speed line", csv_with(rows=GOOD_ROWS + ["99000,0.2,2.0,0.7"]),
         ("only 1 point", "at least 2 points per speed line"), line=12, column="speed_corr_rpm"),
    Case("duplicated point", csv_with(4, GOOD_ROWS[3]), ("duplicates data row 4 (line 9)",), line=10),
    # --- SAE text format ----------------------------------------------------------------------------
    Case("SAE non-numeric cell", sae_with(1, "50000 0.08 x1.28 0.70"), ("'x1.28' is not a number",),
         line=6, column="pressure_ratio", name="map.txt"),
    Case("SAE ragged row", sae_with(3, "80000 0.09 1.90"), ("row has 3 field(s)",), line=8,
         column="efficiency", name="map.txt"),
    Case("SAE missing kind", sae_with(meta="# some map\n"), ("kind is not stated",), name="map.txt"),
    Case("SAE header only", SAE_META + "# columns: speed_corr_rpm mass_flow_corr_kg_s pressure_ratio\n",
         ("no data rows",), line=5, name="map.txt"),
    Case("SAE misspelled column", sae_with(meta=SAE_META + "# columns: speed_corr_rpm mass_flow_corr_kg_s "
                                           "pressure_ratio efficency\n"),
         ("did you mean 'efficiency'",), line=5, column="efficency", name="map.sae"),
    Case("SAE five fields, no columns", sae_with(rows=["1 2 3 4 5", "1 3 2 4 5"]),
         ("5 field(s)", "'# columns:'"), line=5, name="map.txt"),
    Case("SAE commas", sae_with(meta=SAE_META + "# columns: speed_corr_rpm mass_flow_corr_kg_s pressure_ratio\n",
                                rows=["1,2,3", "1,3,2"]),
         ("fields separated by commas ('1,2,3')", "format='canonical'"), line=6, name="map.txt"),
    Case("SAE surge block in a turbine map", sae_with(meta="# kind: turbine\n", tail="# surge line\n1 2\n2 3\n"),
         ("surge-line block in a turbine map",), line=7, name="map.txt"),
    Case("SAE surge row with 3 fields", sae_with(tail="# surge line\n0.05 1.3\n0.09 1.9 0.7\n"),
         ("surge-line row 2: row has 3 fields", "surge-line rows are flow, pressure ratio"), line=12, name="map.txt"),
    Case("SAE surge negative flow", sae_with(tail="# surge line\n0.05 1.3\n-0.09 1.9\n"),
         ("surge-line point 2", "flow >= 0"), line=12, column="mass_flow_corr_kg_s", name="map.txt"),
    Case("SAE empty surge block", sae_with(tail="# surge line\n"), ("surge-line block has no rows",),
         line=10, name="map.txt"),
    Case("SAE duplicated point", sae_with(4, SAE_ROWS[3]), ("duplicates data row 3 (line 8)",), line=9,
         name="map.txt"),
]


def test_table_is_big_and_distinct():
    assert len(CASES) >= 15
    assert len({c.id for c in CASES}) == len(CASES)
    assert len({c.content for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_malformed_file_error_names_problem_line_and_column(case, tmp_path):
    path = tmp_path / case.name
    if isinstance(case.content, bytes):
        path.write_bytes(case.content)
    else:
        path.write_text(case.content)
    with pytest.raises(MapValidationError) as exc:
        read_map(path, **case.kwargs)
    err, msg = exc.value, str(exc.value)
    for s in case.says:
        assert s in msg, f"{s!r} not in {msg!r}"
    assert err.path == str(path) and msg.startswith(str(path))
    assert err.line == case.line
    if case.line is not None:
        assert f"line {case.line}" in msg
    assert err.column == case.column
    if case.column is not None:
        assert f"column '{case.column}'" in msg
    assert err.expected, "every error says what was expected"


def test_warnings_are_reported_not_raised(tmp_path):
    rows = ["50000,0.05,1.30,0.60", "50000,0.08,1.35,0.96",  # rising pressure ratio; efficiency 0.96
            "80000,0.09,1.90,0.70", "80000,0.14,1.70,0.72"]
    p = tmp_path / "warn.csv"
    p.write_text("# kind: compressor\n" + HEAD + "\n".join(rows) + "\n")
    m = read_map(p)
    w = " | ".join(m.warnings)
    assert "reference conditions" in w
    assert "efficiency >= 0.95" in w and "data row 2" in w
    assert "positive-slope" in w and "50000" in w and "80000" not in w.split("positive-slope")[0][-30:]


def test_npss_padding_efficiency_zero_at_ratio_one_is_accepted(tmp_path):
    p = tmp_path / "pad.csv"
    p.write_text("# kind: compressor\n" + HEAD.replace("speed_corr_rpm", "speed_corr_rel")
                 + "0.5,1.0,1.0,0\n0.5,0.8,1.1,0.7\n")
    m = read_map(p)
    assert m.efficiency[0] == 0.0 and any("padding" in w for w in m.warnings)
