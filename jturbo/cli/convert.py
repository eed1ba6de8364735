"""``jturbo convert [PATH] --to canonical|sae --out FILE [--force]``: rewrite a map in another format."""

from __future__ import annotations

from jturbo.cli._common import add_input_arguments, add_output_arguments, load, prepare_output, warn_all
from jturbo.io import FORMATS, write_map


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "convert", help="convert a map between the canonical CSV and the SAE text format",
        description="Read a map and write it in another format (atomically; FILE is never replaced "
                    "without --force).")
    add_input_arguments(p)
    p.add_argument("--to", required=True, choices=FORMATS, help="output format")
    add_output_arguments(p, "map file")
    p.set_defaults(handler=run)


def run(args) -> int:
    out = prepare_output(args)
    m, path = load(args)
    warn_all(m)
    write_map(m, out, format=args.to, overwrite=args.force)
    print(f"wrote {out} ({args.to}, {m.kind}, {m.n_lines} speed lines, {m.n_points} points)")
    return 0
