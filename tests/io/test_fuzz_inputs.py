"""Fuzz (issue 18 acceptance): malformed map and trace files never end in a traceback or a wrong parse.

Valid files (a small hand-written map / trace) are written in several dialects (``,`` or ``;``
separators, decimal points or decimal commas, blanks or tabs for SAE) and mutated: dropped and extra
fields, swapped separators, decimal commas and points, NaN/inf/empty/word cells, huge and tiny
numbers, unit-carrying headers, krpm speeds and percent efficiencies, truncation and junk bytes.

The oracle is an independent reference parser of the documented rules (docs/formats.md): it returns
the numbers a correct reader must produce, or ``None`` where the file must be rejected. Every case must
end in either
- exit 0 of ``jturbo info`` (maps) / a returned trace, whose numbers equal the reference exactly and
  (maps) survive a write/read round trip in both formats; or
- exit 2 with one line ``jturbo: error: <file>...`` (maps) / a ``TraceValidationError`` whose
  message is one line starting with the file.
Mutations that must be rejected (reference ``None``, or a unit mix-up the plausibility checks catch)
may not end in exit 0; an unmutated file may not be rejected.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from jturbo.cli import main
from jturbo.errors import TraceValidationError
from jturbo.io import read_map, sae_point_order, write_map
from jturbo.io.traces import read_trace

# ---- the valid inputs ------------------------------------------------------------------------------
HEAD = ["speed_corr_rpm", "mass_flow_corr_kg_s", "pressure_ratio", "efficiency"]
#: three speed lines of four points: speed [rpm], flow [kg/s], pressure ratio, efficiency
BASE_MAP = np.array([
    [50000.0, 0.0435, 1.3167, 0.5839], [50000.0, 0.0599, 1.3043, 0.6336],
    [50000.0, 0.0812, 1.2511, 0.6602], [50000.0, 0.1003, 1.1523, 0.6121],
    [80000.0, 0.0907, 1.9012, 0.6998], [80000.0, 0.1208, 1.8521, 0.7213],
    [80000.0, 0.1511, 1.7004, 0.7150], [80000.0, 0.1799, 1.4532, 0.6620],
    [110000.0, 0.1502, 2.8123, 0.6901], [110000.0, 0.2004, 2.7012, 0.7302],
    [110000.0, 0.2503, 2.4518, 0.7211], [110000.0, 0.3011, 1.9533, 0.6504],
])
CSV_DIALECTS = [(",", "."), (";", ","), (";", ".")]
SAE_DIALECTS = [("  ", "."), ("  ", ","), ("\t", ".")]
TRACE_DIALECTS = [(",", "."), (";", ","), (";", "."), ("\t", "."), ("\t", ","), (" ", "."), (" ", ",")]
TRACE_ANGLE = -20.0 + 0.5 * np.arange(40)
TRACE_P_BAR = np.round(1.2 + 45.0 * np.exp(-((TRACE_ANGLE + 2.0) / 7.0) ** 2), 5)

BAD_CELLS = ["nan", "NaN", "inf", "-inf", "", " ", "abc", "1e400", "--1", "0x10", "1_000", "1,2,3", "1.2.3",
             "1e", "+-2"]
EXTREMES = ["1e300", "1e-300", "1e-301", "5e-324", "0", "-0", "1e308", "-1", "1e-12", "123456789"]
MAP_UNIT_HEADERS = ["speed_corr_krpm", "speed [rpm]", "speed_corr_rel", "speed_rpm", "mass_flow_g_s",
                    "mass_flow_corr_lb_min", "Pressure_Ratio", "efficiency_pct", "eta"]
TRACE_UNIT_HEADERS = ["p_cyl_psi", "p_cyl_kPa", "p_cyl_MPa", "pressure_bar", "crank_angle_grad", "angle",
                      "crank_angle_rad", "p_cyl"]
JUNK = [b"\x00", b"\xff", b"\xc3", "é".encode(), "\ufeff".encode(), b"\t", b" ", b"#", b";", b",", b".", b"1",
        b"e", b"-", b"\r", b"x", b"\n", b"\"", b"\xef\xbb\xbf"]
MUTATIONS = ["none", "drop_field", "extra_field", "swap_separator", "decimal_comma", "decimal_point",
             "bad_cell", "extreme", "unit_header", "krpm", "percent_efficiency", "truncate", "junk", "empty_row"]
#: mutations after which a correct reader must refuse the file
MUST_FAIL = {"drop_field", "extra_field", "swap_separator", "bad_cell", "unit_header", "krpm",
             "percent_efficiency"}
#: JTURBO_FUZZ_EXAMPLES=N runs N random (not derandomized) examples per test, for a longer search
SETTINGS = settings(max_examples=int(os.environ.get("JTURBO_FUZZ_EXAMPLES", "150")), deadline=None,
                    database=None, derandomize="JTURBO_FUZZ_EXAMPLES" not in os.environ)


def num(x: float, style: str, decimal: str) -> str:
    text = {"repr": repr(float(x)), "g": f"{x:.6g}", "exp": f"{x:.6e}"}[style]
    return text.replace(".", decimal)


# ---- the reference parser (the documented rules, written independently of jturbo.io) ---------------
_POINT = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_COMMA = _POINT.replace(r"\.", ",")


def ref_decimal(cells, sep):
    """'.' or ',' by the rules, or None for a file mixing decimal commas and points."""
    if sep == ",":
        return "."
    comma = any("," in c and re.fullmatch(_COMMA, c) for c in cells)
    point = any("." in c and re.fullmatch(_POINT, c) for c in cells)
    if comma and point:
        return None
    return "," if comma else "."


def ref_number(cell, decimal):
    if not re.fullmatch(_COMMA if decimal == "," else _POINT, cell):
        return None
    x = float(cell.replace(",", "."))
    return x if np.isfinite(x) else None


def ref_table(rows, names, sep, expected_names):
    """Float table of ``rows`` (lists of stripped cells) or None."""
    if names != expected_names or not rows or any(len(r) != len(names) for r in rows):
        return None
    mark = ref_decimal([c for r in rows for c in r], sep)
    if mark is None:
        return None
    out = [[ref_number(c, mark) for c in r] for r in rows]
    if any(x is None for r in out for x in r):
        return None
    return np.array(out)


def ref_text(data: bytes):
    if b"\x00" in data:
        return None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return None


def ref_canonical(data: bytes):
    text = ref_text(data)
    if text is None:
        return None
    header, rows, sep = None, [], ","
    for raw in text.splitlines():
        s = raw.strip()
        if not s:
            continue
        if s.startswith("#"):
            if header is not None:
                return None  # a '#' line after the header is an error
            continue
        if header is None:
            sep = ";" if (";" in s and "," not in s) else ","
            header = [c.strip() for c in s.split(sep)]
        else:
            rows.append([c.strip() for c in s.split(sep)])
    if header is None or '"' in text:
        return None  # (the generated files never quote; a stray quote changes CSV fields)
    return ref_table(rows, header, sep, HEAD)


def ref_sae(data: bytes):
    text = ref_text(data)
    if text is None:
        return None
    names, rows = None, []
    for raw in text.splitlines():
        s = raw.strip()
        if not s:
            continue
        if s.startswith("#"):
            body = s[1:].strip()
            if body.lower().startswith("columns:"):
                if names is not None or rows:
                    return None
                names = body.split(":", 1)[1].split()
            continue
        if ";" in s:
            return None
        fields = s.split()
        if any("," in f and not re.fullmatch(_COMMA, f) for f in fields):
            return None
        if names is None and not rows and not any(re.fullmatch(_POINT, f) or re.fullmatch(_COMMA, f)
                                                  or f.lower().lstrip("+-") in ("nan", "inf", "infinity")
                                                  for f in fields):
            names = fields  # a first line of words is the header
            continue
        rows.append(fields)
    if names is None and rows and len(rows[0]) in (3, 4):
        names = HEAD[: len(rows[0])]  # positional columns: speed, flow, pressure ratio[, efficiency]
    return ref_table(rows, names, None, HEAD)


# ---- generating files --------------------------------------------------------------------------------
def mutate_cells(draw, rows, header, seps, sep, decimal, mutation):
    """Apply a cell-level mutation in place; returns the effective mutation name."""
    r = draw(st.integers(0, len(rows) - 1))
    j = draw(st.integers(0, len(rows[r]) - 1))
    if mutation == "drop_field":
        del rows[r][j]
    elif mutation == "extra_field":
        extra = ["1", "0.5", "x"] + ([""] if sep.strip() else [])  # an empty field between blanks is none
        rows[r].insert(j, draw(st.sampled_from(extra)))
    elif mutation == "swap_separator":
        others = [o for o in (",", ";", " ", "\t") if o.strip() != sep.strip()]
        seps[r] = draw(st.sampled_from(others))
    elif mutation == "decimal_comma":
        if decimal == "," or "." not in rows[r][j]:
            return "none"
        rows[r][j] = rows[r][j].replace(".", ",")
    elif mutation == "decimal_point":
        if decimal == "." or "," not in rows[r][j]:
            return "none"
        rows[r][j] = rows[r][j].replace(",", ".")
    elif mutation == "bad_cell":
        rows[r][j] = draw(st.sampled_from(BAD_CELLS))
    elif mutation == "extreme":
        rows[r][j] = draw(st.sampled_from(EXTREMES))
    elif mutation == "unit_header":
        header[j] = draw(st.sampled_from(MAP_UNIT_HEADERS if len(header) == 4 else TRACE_UNIT_HEADERS))
    elif mutation == "empty_row":
        rows[r] = []
    return mutation


def bytes_mutation(draw, data: bytes, mutation: str) -> bytes:
    if mutation == "truncate":
        return data[: draw(st.integers(0, len(data)))]
    if mutation == "junk":
        k = draw(st.integers(0, len(data)))
        return data[:k] + draw(st.sampled_from(JUNK)) + data[k:]
    return data


@st.composite
def map_files(draw, fmt: str):
    sep, decimal = draw(st.sampled_from(CSV_DIALECTS if fmt == "canonical" else SAE_DIALECTS))
    style = draw(st.sampled_from(["repr", "g", "exp"]))
    mutation = draw(st.sampled_from(MUTATIONS))
    values = BASE_MAP.copy()
    if mutation == "krpm":
        values[:, 0] /= 1000.0
    if mutation == "percent_efficiency":
        values[:, 3] *= 100.0
    rows = [[num(x, style, decimal) for x in p] for p in values]
    header = list(HEAD)
    seps = [sep] * len(rows)
    mutation = mutate_cells(draw, rows, header, seps, sep, decimal, mutation)
    meta = "# kind: compressor\n# name: fuzz\n# T_ref_K: " + num(298.15, "repr", decimal) + "\n"
    if fmt == "canonical":
        head = sep.join(header)
    else:
        head = "# columns: " + " ".join(header)
    body = "\n".join(s.join(r) for s, r in zip(seps, rows))
    data = (meta + head + "\n" + body + "\n").encode()
    return bytes_mutation(draw, data, mutation), mutation


@st.composite
def trace_files(draw):
    sep, decimal = draw(st.sampled_from(TRACE_DIALECTS))
    style = draw(st.sampled_from(["repr", "g", "exp"]))
    mutation = draw(st.sampled_from([m for m in MUTATIONS if m not in ("krpm", "percent_efficiency")]))
    rows = [[num(a, style, decimal), num(p, style, decimal)] for a, p in zip(TRACE_ANGLE, TRACE_P_BAR)]
    header = ["crank_angle_deg", "p_cyl_bar"]
    seps = [sep] * len(rows)
    mutation = mutate_cells(draw, rows, header, seps, sep, decimal, mutation)
    if mutation == "unit_header" and header in (["crank_angle_deg", "p_cyl_kPa"], ["crank_angle_deg", "p_cyl_MPa"],
                                                ["crank_angle_deg", "pressure_bar"], ["crank_angle_rad", "p_cyl_bar"]):
        mutation = "valid_unit_header"  # another documented unit: read in that unit (or refused as implausible)
    body = "\n".join(s.join(r) for s, r in zip(seps, rows))
    data = (sep.join(header) + "\n" + body + "\n").encode()
    return bytes_mutation(draw, data, mutation), mutation


# ---- running the cases ------------------------------------------------------------------------------
def run_info(path: Path):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["info", str(path)])
    return code, out.getvalue(), err.getvalue()


def check_map_case(data: bytes, mutation: str, fmt: str):
    reference = (ref_canonical if fmt == "canonical" else ref_sae)(data)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / ("fuzz.csv" if fmt == "canonical" else "fuzz.txt")
        path.write_bytes(data)
        code, out, err = run_info(path)
        assert code in (0, 2), (code, err)
        if code == 2:
            assert out == "" and err.count("\n") == 1, err
            assert err.startswith(f"jturbo: error: {path}"), err
            assert mutation != "none", f"a valid file was refused: {err}"
            return
        assert reference is not None and mutation not in MUST_FAIL, (
            f"exit 0 for a file that must be refused ({mutation}): {data!r}")
        m = read_map(path)
        got = np.column_stack([m.speed, m.mass_flow, m.pressure_ratio, m.efficiency])
        np.testing.assert_array_equal(got, reference)
        assert m.meta.T_ref_K == 298.15 or mutation in ("junk", "truncate", "extreme")
        # round trip: what was read writes back and reads back to the same numbers
        assert read_map(write_map(m, Path(d) / "rt.csv")) == m
        assert read_map(write_map(m, Path(d) / "rt.txt")) == m.select(sae_point_order(m))


@SETTINGS
@given(map_files("canonical"))
def test_fuzzed_canonical_maps_exit_0_with_the_right_numbers_or_2_with_one_line(case):
    check_map_case(*case, "canonical")


@SETTINGS
@given(map_files("sae"))
def test_fuzzed_sae_maps_exit_0_with_the_right_numbers_or_2_with_one_line(case):
    check_map_case(*case, "sae")


ANGLE_FACTOR = {"deg": 1.0, "rad": 180.0 / np.pi}
PRESSURE_FACTOR = {"pa": 1.0, "kpa": 1e3, "bar": 1e5, "mpa": 1e6}


def ref_trace(data: bytes):
    """(theta_deg, p_Pa) by the documented trace rules, or None."""
    text = ref_text(data)
    if text is None:
        return None
    lines = [s.strip() for s in text.splitlines() if s.strip() and not s.strip().startswith("#")]
    if len(lines) < 2:
        return None
    first = lines[0]
    sep = next((s for s in (";", ",", "\t") if s in first), None)
    def split(s):
        return s.split() if sep is None else [c.strip() for c in s.split(sep)]
    head = split(first)
    m_a = re.fullmatch(r"crank_angle_(deg|rad)", head[0].lower()) if len(head) == 2 else None
    m_p = re.fullmatch(r"(?:p_cyl_|pressure_)(pa|kpa|bar|mpa)", head[1].lower()) if len(head) == 2 else None
    if not (m_a and m_p):
        return None
    table = ref_table([split(s) for s in lines[1:]], ["a", "p"], sep, ["a", "p"])
    if table is None:
        return None
    with np.errstate(over="ignore"):
        return table[:, 0] * ANGLE_FACTOR[m_a.group(1)], table[:, 1] * PRESSURE_FACTOR[m_p.group(1)]


@SETTINGS
@given(trace_files())
def test_fuzzed_traces_read_right_or_fail_with_one_line_naming_the_file(case):
    data, mutation = case
    reference = ref_trace(data)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "trace.csv"
        path.write_bytes(data)
        try:
            t = read_trace(path)
        except TraceValidationError as e:
            msg = str(e)
            assert "\n" not in msg and msg.startswith(str(path)), msg
            assert mutation != "none", f"a valid trace was refused: {msg}"
            return
    assert reference is not None and mutation not in MUST_FAIL, (
        f"a trace that must be refused was read ({mutation}): {data!r}")
    np.testing.assert_array_equal(t.crank_angle_deg, reference[0])
    np.testing.assert_array_equal(t.pressure_Pa, reference[1])


def test_the_reference_parser_reads_the_valid_files_of_every_dialect(tmp_path):
    """The oracle itself: every dialect of the unmutated files gives the base numbers."""
    for k, (sep, dec) in enumerate(CSV_DIALECTS):
        text = "# kind: compressor\n" + sep.join(HEAD) + "\n" + "\n".join(
            sep.join(num(x, "repr", dec) for x in p) for p in BASE_MAP) + "\n"
        np.testing.assert_array_equal(ref_canonical(text.encode()), BASE_MAP)
        path = tmp_path / f"dialect{k}.csv"
        path.write_text(text)
        m = read_map(path)
        np.testing.assert_array_equal(np.column_stack([m.speed, m.mass_flow, m.pressure_ratio, m.efficiency]),
                                      BASE_MAP)
    for sep, dec in TRACE_DIALECTS:
        text = sep.join(["crank_angle_deg", "p_cyl_bar"]) + "\n" + "\n".join(
            sep.join([num(a, "repr", dec), num(p, "repr", dec)]) for a, p in zip(TRACE_ANGLE, TRACE_P_BAR))
        th, p = ref_trace(text.encode())
        np.testing.assert_array_equal(th, TRACE_ANGLE)
        np.testing.assert_array_equal(p, TRACE_P_BAR * 1e5)

