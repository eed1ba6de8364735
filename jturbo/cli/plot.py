"""``jturbo plot [PATH] --out FILE.png [--force]``: draw the map with :func:`jturbo.plot.plot_map`."""

from __future__ import annotations

from pathlib import Path

from jturbo.cli._common import add_input_arguments, add_output_arguments, load, prepare_output, warn_all
from jturbo.errors import JturboError
from jturbo.io import atomic_output


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "plot", help="plot a map to an image file",
        description="Plot a compressor or turbine map (speed lines, efficiency islands) to FILE; the "
                    "format follows the extension (.png, .pdf, .svg, ...). FILE is never replaced "
                    "without --force.")
    add_input_arguments(p)
    add_output_arguments(p, "image file")
    p.add_argument("--dpi", type=float, default=150.0, help="resolution of raster images (default 150)")
    p.set_defaults(handler=run)


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")  # files only: never open a window
    import matplotlib.pyplot as plt

    from jturbo.plot import plot_map

    out = Path(args.out)
    ext = out.suffix.lower().lstrip(".")
    supported = plt.figure().canvas.get_supported_filetypes()
    plt.close("all")
    if ext not in supported:
        raise JturboError(f"cannot write an image as '{out.suffix or out.name}' "
                          f"(expected one of: {', '.join('.' + e for e in sorted(supported))})")
    out = prepare_output(args)
    m, _ = load(args)
    warn_all(m)
    drawn = plot_map(m, ax=None)  # an Axes (compressor) or a tuple of Axes (turbine: flow, efficiency)
    fig = (drawn[0] if isinstance(drawn, (tuple, list)) else drawn).figure
    try:
        with atomic_output(out, overwrite=args.force) as tmp:
            fig.savefig(tmp, format=ext, dpi=args.dpi)
    finally:
        plt.close(fig)
    print(f"wrote {out}")
    return 0
