"""``jturbo import FILE ... --out MAP.csv``: bring a foreign map (CSV/TXT/Excel table, GasTurb, NPSS)
into the canonical format, converting units (see :mod:`jturbo.io.importer`, :mod:`jturbo.io.gasturb`,
:mod:`jturbo.io.npss`). The module is ``import_`` because ``import`` is a Python keyword."""

from __future__ import annotations

from pathlib import Path

from jturbo.cli._common import prepare_output, warn_all
from jturbo.errors import MapValidationError
from jturbo.io import units, write_map
from jturbo.io.gasturb import read_gasturb, write_gasturb
from jturbo.io.importer import import_map
from jturbo.io.npss import read_npss
from jturbo.maps import DEFAULT_SPEED_REL_TOL, KINDS

SOURCES = ("table", "gasturb", "npss")
TARGETS = ("canonical", "sae", "gasturb")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "import", help="import a supplier/digitised table (CSV, TXT, Excel), a GasTurb or an NPSS map",
        description="Read a foreign map, convert flow to kg/s and speed to rpm (or keep relative speed), "
                    "and write it as a canonical map CSV (atomically; never replaces FILE without "
                    "--force). Tables: any delimiter (, ; tab blanks), decimal commas, with or without "
                    "a header line.")
    p.add_argument("path", metavar="FILE", help="the file to import")
    p.add_argument("--from", dest="source", choices=SOURCES, default=None,
                   help="input kind (default: .map/.MAP with a '99' first line -> gasturb, a 'Table' "
                        "statement -> npss, else table)")
    p.add_argument("--columns", help="column roles in file order (flow,speed,pressure_ratio[,efficiency];"
                                     " 'skip' ignores a column) or role=header-name pairs "
                                     "(flow=Mass Flow [lb/min],speed=N,...)")
    p.add_argument("--flow-unit", help="flow unit of a table: kg/s, g/s, kg/min, kg/h, lb/s, lb/min, lb/h "
                                       "(turbines also as_given, parameter_as_given); for gasturb/npss the "
                                       "file's unit (default kg/s resp. lb/s)")
    p.add_argument("--flow-basis", choices=("corrected", "uncorrected"), default="corrected")
    p.add_argument("--speed-unit", help="speed unit of a table: rpm, krpm, rad/s, rev/s, rel, pct")
    p.add_argument("--speed-basis", choices=("corrected", "uncorrected"), default="corrected")
    p.add_argument("--T-ref", dest="T_ref", type=float, metavar="K", help="reference temperature [K]")
    p.add_argument("--p-ref", dest="p_ref", type=float, metavar="Pa", help="reference pressure [Pa]")
    p.add_argument("--T-in", dest="T_in", type=float, metavar="K",
                   help="inlet temperature of uncorrected data [K]")
    p.add_argument("--p-in", dest="p_in", type=float, metavar="Pa",
                   help="inlet pressure of uncorrected data [Pa]")
    p.add_argument("--kind", choices=KINDS, default=None, help="map kind (default compressor for tables)")
    p.add_argument("--sheet", help="spreadsheet sheet name (default: the first sheet)")
    p.add_argument("--speed-tol", type=float, default=DEFAULT_SPEED_REL_TOL, metavar="REL",
                   help="relative speed gap that starts a new speed line (default %(default)s)")
    p.add_argument("--snap-speeds", action="store_true",
                   help="replace each point's speed by its speed line's mean (digitised maps)")
    p.add_argument("--alpha", type=float, help="NPSS maps: the alpha slice (default the first)")
    p.add_argument("--speed-ref-rpm", type=float, metavar="RPM",
                   help="GasTurb: design speed that turns relative speed into rpm (and back when writing)")
    p.add_argument("--name", help="map name (default: the file's stem)")
    p.add_argument("--to", choices=TARGETS, default="canonical", help="output format (default canonical)")
    p.add_argument("--out", required=True, metavar="MAP", help="map file to write")
    p.add_argument("--force", action="store_true", help="replace MAP if it exists")
    p.set_defaults(handler=run)


def detect_source(path) -> str:
    """``gasturb``, ``npss`` or ``table`` for ``path`` (see the ``--from`` help)."""
    p = Path(path)
    if p.suffix.lower() in (".xlsx", ".xlsm", ".xls", ".ods"):
        return "table"
    head = p.read_bytes()[:4096].decode("utf-8", errors="replace")
    first = head.lstrip().split("\n", 1)[0].split()
    if p.suffix.lower() == ".map" and first and first[0] == "99":
        return "gasturb"
    if "Table" in head and "{" in head:
        return "npss"
    return "table"


def _need(args, *names):
    for n in names:
        if getattr(args, n) is None:
            opt = "--" + n.replace("_", "-")
            raise MapValidationError(f"{args.path}: {opt} is required to import a table",
                                     expected=f"{opt} (see jturbo import --help)")


def _check_flow_unit(unit: str) -> None:
    if str(unit).lower() not in ("as_given", "parameter_as_given"):
        units.flow_unit(unit)


def read_foreign(args):
    source = args.source or detect_source(args.path)
    if source == "gasturb":
        kw = {} if args.flow_unit is None else {"flow_unit": args.flow_unit}
        return read_gasturb(args.path, kind=args.kind, speed_ref_rpm=args.speed_ref_rpm, **kw), source
    if source == "npss":
        kw = {} if args.flow_unit is None else {"flow_unit": args.flow_unit}
        return read_npss(args.path, kind=args.kind, alpha=args.alpha, **kw), source
    _need(args, "columns", "flow_unit", "speed_unit")
    for option, check in (("--flow-unit", _check_flow_unit), ("--speed-unit", units.speed_unit)):
        try:
            check(args.flow_unit if option == "--flow-unit" else args.speed_unit)
        except units.UnitError as e:
            raise units.UnitError(f"{args.path}: {option}: {e}") from None
    m = import_map(args.path, columns=args.columns, flow_unit=args.flow_unit, speed_unit=args.speed_unit,
                   kind=args.kind or "compressor", flow_basis=args.flow_basis, speed_basis=args.speed_basis,
                   T_ref=args.T_ref, p_ref=args.p_ref, T_in=args.T_in, p_in=args.p_in, sheet=args.sheet,
                   speed_rel_tol=args.speed_tol, snap_speeds=args.snap_speeds, name=args.name)
    return m, source


def run(args) -> int:
    out = prepare_output(args)
    m, source = read_foreign(args)
    if source != "table" and (args.T_ref is not None or args.p_ref is not None):
        m = m.replace(T_ref_K=args.T_ref, p_ref_Pa=args.p_ref)
    if source != "table" and args.name is not None:
        m = m.replace(name=args.name)
    warn_all(m)
    if args.to == "gasturb":
        write_gasturb(m, out, overwrite=args.force, speed_ref_rpm=args.speed_ref_rpm)
    else:
        write_map(m, out, format=args.to, overwrite=args.force)
    s = m.summary()
    print(f"wrote {out} ({args.to}, {m.kind}, {m.n_lines} speed lines, {m.n_points} points; "
          f"flow {s['flow_range'][0]:.6g}..{s['flow_range'][1]:.6g} [{s['flow_column']}], "
          f"speed {s['speed_range'][0]:.6g}..{s['speed_range'][1]:.6g} [{s['speed_column']}])")
    return 0
