"""Writes notebooks/data_driven_families.ipynb (run once after editing the cells below)."""

from pathlib import Path

import nbformat as nbf

cells = [
    nbf.v4.new_markdown_cell(
        "# Data-driven compressor families and physics-informed extrapolation (GT35V)\n\n"
        "Moving least squares (`mls`, spec 02 §2.1), Moraal's neural network (`mlp`, Model II with pressure "
        "ratio and efficiency from one network; `mlp_model1`, flow from pressure ratio, spec 02 §2.6) and the "
        "grey box + MLS hybrid (`hybrid`, thesis Figure 2.22) on the bundled GT35V gas-stand map. Each is fitted "
        "plainly and with the lab's physics-informed penalties (`physics_weight > 0`: soft penalties for the "
        "requirements of spec 02 §2.8 on virtual points outside the map), and judged twice: inside the map "
        "(relative pressure-ratio error, efficiency error in points) and outside it, on the 20 krpm - zero flow "
        "grid, by the numeric sanity checks of `jturbo.lab.sanity`."),
    nbf.v4.new_code_cell(
        "import time\n"
        "import matplotlib.pyplot as plt\n"
        "import numpy as np\n"
        "import pandas as pd\n"
        "import jturbo\n"
        "from jturbo.api import in_map_metrics\n"
        "from jturbo.compressor import mlp as mlp_module\n"
        "from jturbo.compressor import mls as mls_module\n"
        "from jturbo.compressor.physics import DEFAULT_WEIGHT\n"
        "from jturbo.data import sample_path\n"
        "from jturbo.lab.sanity import checks_for_items, sanity_scores\n"
        "from jturbo.plot import plot_compressor_map, plot_speed_lines, shade_extrapolated_region\n"
        "t_start = time.perf_counter()\n"
        "m = jturbo.read_map(sample_path())\n"
        "W = DEFAULT_WEIGHT\n"
        "ITEMS = checks_for_items(1, 2, 4, 5, 6)  # the checks of spec 02 §2.8 items 1, 2, 4, 5, 6\n"
        "print(m, '| physics weight', W)"),
    nbf.v4.new_markdown_cell(
        "## In-map error and §2.8 checks, plain and with physics penalties\n\n"
        "`failed` lists the checks of spec 02 §2.8 items 1, 2, 4, 5, 6 that fail on the grid from 20 krpm to "
        "the top speed and from zero flow to each line's end. The grey boxes `canova` and `ellipse` get the "
        "same penalties through the generic penalised polish, for comparison."),
    nbf.v4.new_code_cell(
        "FAMILIES = ['mls', 'mlp', 'hybrid', 'canova', 'ellipse']\n"
        "fits, rows = {}, []\n"
        "for name in FAMILIES:\n"
        "    for w in (0.0, W):\n"
        "        t0 = time.perf_counter()\n"
        "        fit = jturbo.fit(m, family=name, physics_weight=w)\n"
        "        dt = time.perf_counter() - t0\n"
        "        fits[name, w] = fit\n"
        "        met = {r['output']: r for r in in_map_metrics(fit, m)}\n"
        "        checks = sanity_scores(fit, m, speed_min=20000.0)\n"
        "        failed = sorted({r['check'] for r in checks if r['check'] in ITEMS and r['passed'] is False})\n"
        "        rows.append({'family': name, 'physics_weight': w, 'converged': fit.converged,\n"
        "                     'pr_rms_pct': met['pressure_ratio']['rms_pct'],\n"
        "                     'eff_rms_pts': met['efficiency']['rms_pct'] if 'efficiency' in met else np.nan,\n"
        "                     'failed (items 1,2,4,5,6)': ', '.join(failed) or '-', 'fit_s': dt})\n"
        "table = pd.DataFrame(rows)\n"
        "print(table.round(3).to_string(index=False))"),
    nbf.v4.new_markdown_cell(
        "## MLS: leave-one-speed-line-out error (the thesis' \"±1 % inside the map\")\n\n"
        "Every speed line is predicted from the others (the MLS radii are chosen by minimising exactly this "
        "error); the lowest and highest lines are extrapolations, the others interpolations."),
    nbf.v4.new_code_cell(
        "speeds = m.line_speeds\n"
        "fam = jturbo.compressor.get_family('mls')\n"
        "loso = []\n"
        "for k, s in enumerate(speeds):\n"
        "    keep = np.asarray(m.line) != k\n"
        "    f = fam.fit(m.select(keep))\n"
        "    pr = f.predict_pressure_ratio(m.speed[~keep], m.mass_flow[~keep])\n"
        "    e = 100.0 * (pr / m.pressure_ratio[~keep] - 1.0)\n"
        "    loso.append({'left out (rpm)': s, 'interior': 0 < k < len(speeds) - 1, 'n': int(e.size),\n"
        "                 'rms_pct': float(np.sqrt(np.mean(e ** 2))), 'max_pct': float(np.max(np.abs(e)))})\n"
        "loso = pd.DataFrame(loso)\n"
        "print(loso.round(3).to_string(index=False))\n"
        "inner = loso[loso['interior']]\n"
        "print(f\"interior lines: RMS {np.sqrt(np.average(inner.rms_pct ** 2, weights=inner.n)):.2f} %\")"),
    nbf.v4.new_markdown_cell(
        "## MLP multistart statistics (384 starts in one vmapped Levenberg-Marquardt program)\n\n"
        "Moraal needed many restarts; here every start is a lane of one batched solve. The starts are spread "
        "over 13 efficiency weights (about 30 each) and raced by successive halving (all starts a short step "
        "budget, the best quarter and then the best sixteenth continue, the winner runs to convergence). A "
        "start's score is max(PR RMS / 0.5 %, efficiency RMS / 1.5 points); it *succeeds* when its score is "
        "within 10 % of the best start's; it is *acceptable* when its in-map errors meet the acceptance "
        "tolerances. Costs are those at each start's own weight and step budget (the histogram mixes them; "
        "the fully-run starts are counted separately)."),
    nbf.v4.new_code_cell(
        "def show_statistics(ax, name, st):\n"
        "    c = np.asarray(st['costs'], float)\n"
        "    c = c[np.isfinite(c)]\n"
        "    ax.hist(np.log10(c), bins=40, color='tab:blue')\n"
        "    ax.axvline(np.log10(c.min()), color='tab:red', linestyle='--', label='best start')\n"
        "    ax.set_xlabel('log10 final cost'); ax.set_ylabel('starts'); ax.legend()\n"
        "    ax.set_title(f\"{name}: {st['n_starts']} starts, success {100 * st['success_fraction']:.1f} %, \"\n"
        "                 f\"acceptable {100 * st['acceptable_fraction']:.1f} %\", fontsize=9)\n"
        "    print(name, 'n_starts', st['n_starts'], '| success fraction', round(st['success_fraction'], 3),\n"
        "          f\"({st['success_criterion']})\", '| acceptable fraction', round(st['acceptable_fraction'], 3),\n"
        "          f\"({st['acceptable_criterion']})\")\n"
        "    print('  cost quantiles', {k: float(f'{v:.3g}') for k, v in st['cost_quantiles'].items()})\n"
        "    if 'success_fraction_fully_run' in st:\n"
        "        print('  starts that ran every stage: success fraction', round(st['success_fraction_fully_run'], 3))\n"
        "\n"
        "st = mlp_module.multistart_statistics(fits['mlp', 0.0])\n"
        "fig, ax = plt.subplots(figsize=(6.5, 3.8))\n"
        "show_statistics(ax, 'mlp', st)\n"
        "b = st['balance']\n"
        "print(f\"efficiency weight: multistart at {st['efficiency_weight_start']:.3g}, chosen {b['weight']:.3g} \"\n"
        "      f\"({b['criterion']})\")\n"
        "fig.tight_layout()"),
    nbf.v4.new_markdown_cell(
        "## Model I: flow from pressure ratio\n\n"
        "Moraal found a Model I network \"practically impossible\". The same network with and without the "
        "physics penalties (stated through the Model I network: flow falls as pressure ratio rises, zero flow "
        "at the zero-flow pressure ratio, no crossing of lines):"),
    nbf.v4.new_code_cell(
        "rows1 = []\n"
        "for w in (0.0, W):\n"
        "    f = jturbo.fit(m, family='mlp_model1', direction='I', physics_weight=w)\n"
        "    fits['mlp_model1', w] = f\n"
        "    met = {r['output']: r for r in in_map_metrics(f, m)}\n"
        "    st1 = mlp_module.multistart_statistics(f)\n"
        "    rows1.append({'physics_weight': w, 'converged': f.converged, 'flow_rms_pct': met['mass_flow']['rms_pct'],\n"
        "                  'success_fraction': st1['success_fraction'], 'acceptable_fraction': st1['acceptable_fraction']})\n"
        "print(pd.DataFrame(rows1).round(3).to_string(index=False))\n"
        "fig, ax = plt.subplots(figsize=(6.5, 3.8))\n"
        "show_statistics(ax, 'mlp_model1', mlp_module.multistart_statistics(fits['mlp_model1', 0.0]))\n"
        "fig.tight_layout()"),
    nbf.v4.new_markdown_cell(
        "## Extrapolation to 20 krpm: plain (left) and with physics penalties (right)\n\n"
        "Measured points, fitted lines at the mapped speeds (solid) and extrapolated lines at 20 and 35 krpm "
        "(dashed); the hatched area lies outside the measured map."),
    nbf.v4.new_code_cell(
        "speeds_extra = [20000.0, 35000.0]\n"
        "show = ['mls', 'mlp', 'hybrid']\n"
        "fig, axes = plt.subplots(len(show), 2, figsize=(13, 4.6 * len(show)), squeeze=False)\n"
        "for row, name in zip(axes, show):\n"
        "    for ax, w in zip(row, (0.0, W)):\n"
        "        fit = fits[name, w]\n"
        "        plot_compressor_map(m, ax=ax, efficiency_contours=False, legend=False, mark_peak=False,\n"
        "                            title=f'{name}, physics weight {w:g}')\n"
        "        shade_extrapolated_region(ax, m)\n"
        "        fitted = [(s, d['mass_flow'], d['pressure_ratio']) for s in m.line_speeds\n"
        "                  for d in [fit.speed_line(s, flow_max=1.1 * m.mass_flow.max())]]\n"
        "        extra = [(s, d['mass_flow'], d['pressure_ratio']) for s in speeds_extra\n"
        "                 for d in [fit.speed_line(s, flow_max=1.1 * m.mass_flow.max())]]\n"
        "        plot_speed_lines(ax, fitted, label=False, style={'color': 'tab:red', 'linewidth': 1.2})\n"
        "        plot_speed_lines(ax, extra, extrapolated=True, style={'color': 'tab:blue'})\n"
        "        ax.set_xlim(0, 1.1 * m.mass_flow.max()); ax.set_ylim(0.9, 1.08 * m.pressure_ratio.max())\n"
        "fig.tight_layout()"),
    nbf.v4.new_markdown_cell(
        "## The hybrid's blend band is C¹\n\n"
        "Pressure ratio and its speed derivative at a fixed flow across the blend band (shaded): Canova below, "
        "MLS above, no step and no kink."),
    nbf.v4.new_code_cell(
        "hyb = fits['hybrid', 0.0]\n"
        "n_a, n_b = np.asarray(hyb.params['flow']['band'], float)\n"
        "s = np.linspace(n_a - 1.5 * (n_b - n_a), n_b + 1.5 * (n_b - n_a), 401)\n"
        "q = np.full_like(s, 0.5 * float(np.min(m.mass_flow[np.asarray(m.line) == 0])))\n"
        "pr = hyb.predict_pressure_ratio(s, q)\n"
        "fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 3.6))\n"
        "for ax in (a1, a2):\n"
        "    ax.axvspan(n_a, n_b, color='0.9', label='blend band')\n"
        "a1.plot(s, pr, label='hybrid')\n"
        "a1.plot(s, fits['canova', 0.0].predict_pressure_ratio(s, q), '--', label='canova')\n"
        "a1.plot(s, fits['mls', 0.0].predict_pressure_ratio(s, q), ':', label='mls')\n"
        "a1.set_xlabel('corrected speed [rpm]'); a1.set_ylabel('pressure ratio [-]'); a1.legend()\n"
        "a2.plot(0.5 * (s[1:] + s[:-1]), np.diff(pr) / np.diff(s))\n"
        "a2.set_xlabel('corrected speed [rpm]'); a2.set_ylabel('dPi/dN [1/rpm]')\n"
        "fig.tight_layout()\n"
        "print(f'notebook ran in {time.perf_counter() - t_start:.0f} s')"),
]

nb = nbf.v4.new_notebook()
nb["cells"] = cells
nb["metadata"]["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
out = Path(__file__).resolve().parents[1] / "notebooks" / "data_driven_families.ipynb"
nbf.write(nb, out)
print("wrote", out)
