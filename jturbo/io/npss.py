"""NPSS map-table files (NPSS "NEO" ``Table`` syntax): read compressor (R-line) and turbine maps.

NPSS component maps (the source of the pyCycle maps in ``shared/data/maps/pycycle_npss_maps``, see
its PROVENANCE.md) are nested tables::

    Subelement CompressorRlineMap S_map {          // optional wrapper; scalars are kept as notes
       NcMapDes = 1.0;  RlineMapDes = 2.0;
       Table TB_Wc(real alphaMap, real NcMap, real RlineMap) {
          alphaMap = 0.0 {
             NcMap = 0.5 {
                RlineMap = { 1.0, 1.2, 1.4 }          // innermost axis
                WcMap    = { 7.267, 7.543, 7.802 }    // values, one per axis value
             }
             NcMap = 0.6 { ... }
          }
          NcMap.interp = "lagrange3";                 // interpolation settings: ignored
       }
       Table TB_PR(...)  { ... }    Table TB_eff(...) { ... }
    }

``//`` and ``/* */`` comments; value lists may wrap over lines. Tables may have 3 arguments (alpha,
speed, R-line) or 2 (speed, R-line). Names do not matter, only the hierarchy: in a leaf block the
array named like the table's last argument is the axis (else the first array), the other the values.
Which table is which comes from its name: ``PR`` = pressure ratio, ``eff`` = efficiency, ``Wc``,
``Wp``, ``W``, ``flow`` = flow.

Conversion: a compressor map (it has a PR table) becomes a :class:`CompressorMap` with speed = NcMap
(``speed_corr_rel``, relative corrected speed), flow = Wc times the factor of ``flow_unit`` (NPSS maps
are in lbm/s: default ``"lb/s"``) in kg/s, ``beta`` = R-line. A turbine map (flow and efficiency
tables over (alpha, Np, PR)) becomes a :class:`TurbineMap` with speed = Np (``speed_corr_pct``),
expansion ratio = the PR axis, flow = Wp as given (``flow_parameter_as_given``). Maps with an alpha
axis give one slice: ``alpha`` (default the first alpha value).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from jturbo.errors import MapValidationError
from jturbo.io import units
from jturbo.io._parse import fmt, read_text
from jturbo.maps import CompressorMap, MapMeta, TurbineMap, validate_map

_TOKEN = re.compile(r"""
    (?P<ws>\s+) | (?P<comment>//[^\n]*|/\*.*?\*/) | (?P<string>"[^"]*") |
    (?P<number>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?) | (?P<name>[A-Za-z_][\w.]*) |
    (?P<punct>[{}()=,;]) | (?P<bad>.)
""", re.VERBOSE | re.DOTALL)


@dataclass
class NpssTable:
    """A parsed table: ``args`` (argument names), ``leaves`` = {(outer axis values...): (axis, values)}."""

    name: str
    args: list[str]
    line: int
    leaves: dict = field(default_factory=dict)


def _tokens(text: str, path):
    out, line = [], 1
    for m in _TOKEN.finditer(text):
        kind, value = m.lastgroup, m.group()
        if kind == "bad":
            raise MapValidationError(f"unexpected character '{value}'", path=path, line=line,
                                     expected="NPSS table syntax")
        if kind not in ("ws", "comment"):
            out.append((kind, value, line))
        line += value.count("\n")
    return out


class _Parser:
    def __init__(self, text, path):
        self.path = path
        self.toks = _tokens(text, path)
        self.i = 0
        self.tables: list[NpssTable] = []
        self.scalars: list[tuple[str, str]] = []

    def peek(self, k=0):
        j = self.i + k
        return self.toks[j] if j < len(self.toks) else ("eof", "", self.toks[-1][2] if self.toks else 1)

    def take(self, value=None, kind=None):
        t = self.peek()
        if (value is not None and t[1] != value) or (kind is not None and t[0] != kind):
            want = value if value is not None else kind
            got = "the end of the file" if t[0] == "eof" else f"'{t[1]}'"
            raise MapValidationError(f"found {got}", path=self.path, line=t[2],
                                     expected=f"'{want}' (NPSS table syntax)")
        self.i += 1
        return t

    def body(self, closing: bool):
        while True:
            k, v, line = self.peek()
            if k == "eof":
                if closing:
                    raise MapValidationError("missing '}'", path=self.path, line=line,
                                             expected="a closing brace for every '{'")
                return
            if v == "}" and closing:
                self.i += 1
                return
            if v == ";":
                self.i += 1
            elif k == "name" and v == "Subelement":
                self.i += 1
                while self.peek()[1] != "{":
                    self.take(kind="name")
                self.take("{")
                self.body(True)
            elif k == "name" and v == "Table":
                self.table()
            elif k == "name" and self.peek(1)[1] == "=":
                self.i += 2
                vk, vv, _ = self.peek()
                if vk in ("number", "string", "name"):
                    self.i += 1
                    if vk == "number" and "." not in v:
                        self.scalars.append((v, vv))
                elif vv == "{":  # a list outside a table: skip it
                    self.values()
                else:
                    self.take(kind="number")
            else:
                raise MapValidationError(f"unexpected '{v}'", path=self.path, line=line,
                                         expected="Subelement, Table or 'name = value;'")

    def table(self):
        self.take("Table")
        name = self.take(kind="name")[1]
        line = self.peek()[2]
        self.take("(")
        args = []
        while self.peek()[1] != ")":
            t = self.take(kind="name")
            if self.peek()[0] == "name":  # "real NcMap"
                t = self.take(kind="name")
            args.append(t[1])
            if self.peek()[1] == ",":
                self.i += 1
        self.take(")")
        if not 1 <= len(args) <= 3:
            raise MapValidationError(f"table '{name}' has {len(args)} arguments", path=self.path, line=line,
                                     expected="1 to 3 arguments (alpha, speed, R-line)")
        tab = NpssTable(name, args, line)
        self.take("{")
        self.level(tab, ())
        self.tables.append(tab)

    def level(self, tab: NpssTable, keys: tuple):
        """Inside ``{``: nested ``AXIS = number { ... }`` blocks or the leaf arrays; consumes ``}``."""
        arrays = []
        while True:
            k, v, line = self.peek()
            if v == "}":
                self.i += 1
                break
            if k == "eof":
                raise MapValidationError(f"table '{tab.name}' is not closed", path=self.path, line=line,
                                         expected="'}'")
            if v == ";":
                self.i += 1
                continue
            if k != "name" or self.peek(1)[1] != "=":
                raise MapValidationError(f"unexpected '{v}' in table '{tab.name}'", path=self.path,
                                         line=line, expected="'AXIS = value {' or 'NAME = { values }'")
            self.i += 2
            nk, nv, nline = self.peek()
            if nv == "{":
                arrays.append((v, nline, self.values()))
            elif nk == "number" and self.peek(1)[1] == "{":
                self.i += 2
                self.level(tab, keys + (float(nv),))
            elif nk in ("number", "string", "name"):  # X.interp = "linear"; and similar settings
                self.i += 1
            else:
                self.take(kind="number")
        if arrays:
            self.leaf(tab, keys, arrays)

    def values(self) -> np.ndarray:
        self.take("{")
        out = []
        while self.peek()[1] != "}":
            out.append(float(self.take(kind="number")[1]))
            if self.peek()[1] == ",":
                self.i += 1
        self.take("}")
        return np.array(out)

    def leaf(self, tab, keys, arrays):
        line = arrays[0][1]
        if len(arrays) != 2:
            raise MapValidationError(f"table '{tab.name}' has a block with {len(arrays)} value list(s)",
                                     path=self.path, line=line,
                                     expected="two lists: the innermost axis and the values")
        if len(keys) != len(tab.args) - 1:
            raise MapValidationError(f"table '{tab.name}' nests {len(keys) + 1} levels", path=self.path,
                                     line=line, expected=f"{len(tab.args)} levels ({', '.join(tab.args)})")
        named = [a for a in arrays if a[0].lower() == tab.args[-1].lower()]
        axis = named[0] if named else arrays[0]
        vals = arrays[1] if axis is arrays[0] else arrays[0]
        if axis[2].size != vals[2].size:
            raise MapValidationError(f"'{vals[0]}' has {vals[2].size} values but '{axis[0]}' has "
                                     f"{axis[2].size}", path=self.path, line=vals[1],
                                     expected="one value per axis value")
        if keys in tab.leaves:
            raise MapValidationError(f"table '{tab.name}' repeats the block {keys}", path=self.path,
                                     line=line, expected="each axis value once")
        tab.leaves[keys] = (axis[2], vals[2])


def _role(name: str) -> str | None:
    low = name.lower()
    if "eff" in low:
        return "eff"
    if re.search(r"pr(?![a-z])|pr$|pres", low) and "wp" not in low:
        return "pr"
    if re.search(r"w|flow", low):
        return "flow"
    return None


def parse_npss_tables(text: str, *, path=None) -> tuple[list[NpssTable], list[tuple[str, str]]]:
    """All tables of an NPSS map text and its top-level ``name = number`` scalars."""
    p = _Parser(text, None if path is None else str(path))
    p.body(False)
    if not p.tables:
        raise MapValidationError("no 'Table' found", path=p.path,
                                 expected="NPSS tables such as 'Table TB_Wc(real alphaMap, real NcMap, "
                                          "real RlineMap) { ... }'")
    return p.tables, p.scalars


def parse_npss(text: str, *, path=None, kind: str | None = None, alpha: float | None = None,
               flow_unit: str = "lb/s"):
    """Parse an NPSS map text into a :class:`CompressorMap` or :class:`TurbineMap` (module docstring)."""
    spath = None if path is None else str(path)
    tables, scalars = parse_npss_tables(text, path=spath)
    by_role = {}
    for t in tables:
        r = _role(t.name)
        if r is None or len(t.args) < 2:  # 1-argument tables: Reynolds corrections and the like
            continue
        if r in by_role:
            raise MapValidationError(f"two {r} tables: '{by_role[r].name}' and '{t.name}'", path=spath,
                                     line=t.line, expected="one table per quantity")
        by_role[r] = t
    file_kind = "compressor" if "pr" in by_role else "turbine"
    if kind is not None and kind != file_kind:
        raise MapValidationError(f"the file is a {file_kind} map but a {kind} map was requested",
                                 path=spath, expected=f"kind '{file_kind}'")
    if "flow" not in by_role:
        raise MapValidationError("no flow table (TB_Wc / TB_Wp)", path=spath,
                                 expected="a table whose name holds Wc, Wp, W or flow")
    ref = by_role["flow"]
    alphas = sorted({k[0] for k in ref.leaves}) if len(ref.args) == 3 else [None]
    if alpha is None:
        a = alphas[0]
    else:
        if alphas == [None] or float(alpha) not in alphas:
            raise MapValidationError(f"alpha {alpha} is not in the map", path=spath, line=ref.line,
                                     expected="one of " + ", ".join(fmt(x) for x in alphas if x is not None))
        a = float(alpha)
    keys = sorted(k for k in ref.leaves if len(ref.args) < 3 or k[0] == a)
    cols = {}
    for r, t in by_role.items():
        t_keys = sorted(k for k in t.leaves if len(t.args) < 3 or k[0] == a)
        if len(t.args) != len(ref.args) or t_keys != keys:
            raise MapValidationError(f"table '{t.name}' has another grid than '{ref.name}'", path=spath,
                                     line=t.line, expected="the same alpha and speed values in every table")
        axis_all, vals_all = [], []
        for k in keys:
            axis, vals = t.leaves[k]
            ref_axis = ref.leaves[k][0]
            if not np.array_equal(axis, ref_axis):
                raise MapValidationError(f"table '{t.name}' at {k} has another {t.args[-1]} axis than "
                                         f"'{ref.name}'", path=spath, line=t.line,
                                         expected="the same axis values in every table")
            axis_all.append(axis)
            vals_all.append(vals)
        cols[r] = np.concatenate(vals_all)
        cols["axis"] = np.concatenate(axis_all)
    speed = np.concatenate([np.full(ref.leaves[k][0].size, k[-1]) for k in keys])
    notes = [("format", "NPSS map table")]
    if a is not None:
        notes.append(("alpha", f"{fmt(a)} (slice of {len(alphas)} alpha value(s))"))
    notes += [(f"npss_{k}", v) for k, v in scalars]
    eff = cols.get("eff")
    if file_kind == "compressor":
        f = units.flow_factor(flow_unit)
        notes += [("speed", "relative corrected speed NcMap (1.0 = map design)"),
                  ("flow_unit", f"{units.flow_unit(flow_unit)} in the file, converted to kg/s (x {fmt(f)})"),
                  ("beta", "NPSS R-line (RlineMap)")]
        meta = MapMeta(kind="compressor", speed_column="speed_corr_rel", notes=tuple(notes))
        m = CompressorMap(speed=speed, mass_flow=cols["flow"] * f, pressure_ratio=cols["pr"],
                          efficiency=eff, beta=cols["axis"], meta=meta)
    else:
        notes += [("speed", "NPSS speed parameter NpMap, percent of map design"),
                  ("flow_unit", "NPSS flow parameter Wp, map units as given"),
                  ("expansion_ratio", "p_in/p_out (the PR axis of the tables)")]
        meta = MapMeta(kind="turbine", speed_column="speed_corr_pct", flow_column="flow_parameter_as_given",
                       notes=tuple(notes))
        m = TurbineMap(speed=speed, mass_flow=cols["flow"], expansion_ratio=cols["axis"], efficiency=eff,
                       meta=meta)
    validate_map(m, path=spath)
    return m


def read_npss(path, **kwargs):
    """Read an NPSS map-table file (see :func:`parse_npss` for the keyword arguments)."""
    return parse_npss(read_text(path), path=path, **kwargs)
