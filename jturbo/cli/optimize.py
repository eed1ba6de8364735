"""``jturbo optimize STUDY.toml | --study bsfc_min --out DIR [--force] [--json]``: a constrained calibration
study through the engine model (issue 22, spec 07).

The study file (:mod:`jturbo.studies.spec`) names the engine, the maps and families, the cases, the
optimised controls with their bounds, the objective and the constraints; ``--study bsfc_min`` runs the
built-in study 2 (BSFC-min of the Cursor 8 CNG engine, |dBT| <= 1 %, TLF/TLF_ref <= 0.85, five cases;
maps from the repository's data/). The study is validated before anything is fitted or compiled: a
malformed file, an unknown control, a constraint on an output the model lacks, infeasible bounds, a missing
map is one line ``jturbo: error: ...`` and exit 2. Progress goes to stderr.

``--json`` prints the result object of :func:`jturbo.studies.run.run_study` (``{"study", "cases": [{"case",
"converged", "objective_base", "objective_opt", "change_pct", "controls_base", "controls_opt",
"constraints": [{"name", "value", "limit", "active", "multiplier", ...}], "kkt_residual", "iterations",
...}], ...}``). ``--out DIR`` receives ``result.json``, ``cases.csv``, four figures and ``study.toml``
(:mod:`jturbo.studies.report`) through :mod:`jturbo.io.output_folder`. Exit 0 when every case converged,
1 when one did not (results written, the reason per case), 2 for bad input.
"""

from __future__ import annotations

import json
from pathlib import Path

from jturbo.cli._common import add_result_folder_arguments, progress
from jturbo.errors import JturboError

EXIT_NOT_CONVERGED = 1


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "optimize", help="constrained calibration study through the engine model (BSFC-min with a TLF limit)",
        description="Solve a calibration study (minimum BSFC under torque and thermal-load constraints) for all "
                    "its cases in one vmapped SQP call with exact gradients. Exit 0, 1 if a case did not "
                    "converge, 2 for bad input.")
    p.add_argument("study_file", nargs="?", metavar="STUDY.toml", help="study file (see docs/guide/optimize.md)")
    p.add_argument("--study", metavar="NAME", help="a built-in study instead of a file: bsfc_min")
    add_result_folder_arguments(p, "result.json, cases.csv and figures")
    p.set_defaults(handler=run)




def run(args) -> int:
    from jturbo.studies.spec import BUILTIN, load_study

    if bool(args.study_file) == bool(args.study):
        raise JturboError("optimize: give a STUDY.toml file or --study NAME (one of them)")
    if args.study and args.study not in BUILTIN:
        raise JturboError(f"optimize: unknown built-in study {args.study!r} (built in: {', '.join(BUILTIN)}; "
                          "the diesel NO-min study is not built)")
    if not args.out:
        raise JturboError("optimize: --out DIR is required")
    spec = load_study(args.study_file or args.study)
    from jturbo.cli._common import command_line
    from jturbo.io.output_folder import output_folder
    from jturbo.studies.report import write_result_folder
    from jturbo.studies.run import run_study

    say = progress("optimize")
    inputs = [spec.compressor_map, spec.turbine_map] + ([spec.path] if spec.path else [])
    with output_folder(Path(args.out), force=args.force, inputs=inputs, command=command_line()) as tmp:
        run_ = run_study(spec, say)
        say("writing results")
        write_result_folder(tmp, run_.result, run_.histories, spec.resolved_source())
    result = run_.result
    if args.json:
        print(json.dumps(result))
    else:
        for c in result["cases"]:
            state = "converged" if c["converged"] else f"NOT CONVERGED: {c['reason']}"
            act = ", ".join(k["name"] for k in c["constraints"] if k["active"]) or "none"
            ctl = ", ".join(f"{n} {c['controls_base'][n]:.3g} -> {v:.3g}" for n, v in c["controls_opt"].items())
            change = "n/a" if c["change_pct"] is None else f"{c['change_pct']:+.2f} %"
            print(f"{c['case']:>16}: {c['objective']} {c['objective_base']:.2f} -> {c['objective_opt']:.2f} "
                  f"({change}); {ctl}; active: {act}; KKT {c['kkt_residual']:.1e}, {c['iterations']} it; {state}")
        print(f"results in {args.out}")
    return 0 if result["all_converged"] else EXIT_NOT_CONVERGED
