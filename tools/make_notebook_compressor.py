"""Writes notebooks/compressor_families.ipynb (run once after editing the cells below)."""

import nbformat as nbf

cells = [
    nbf.v4.new_markdown_cell(
        "# Compressor grey-box families on the GT35V map\n\n"
        "Every registered grey-box family is fitted to the bundled GT35V gas-stand map (Model II: pressure "
        "ratio from flow), judged inside the map (relative pressure-ratio error, efficiency error in points) "
        "and extrapolated to 20 krpm and zero flow, where the physical checks of spec 02 §2.8 are scored "
        "numerically. Dashed lines are extrapolated; the grey hatched area lies outside the measured map."),
    nbf.v4.new_code_cell(
        "import time\n"
        "import matplotlib.pyplot as plt\n"
        "import numpy as np\n"
        "import pandas as pd\n"
        "import jturbo\n"
        "from jturbo.api import in_map_metrics\n"
        "from jturbo.compressor import family_names\n"
        "from jturbo.data import sample_path\n"
        "from jturbo.lab.sanity import sanity_scores\n"
        "from jturbo.plot import plot_compressor_map, plot_speed_lines, shade_extrapolated_region\n"
        "t_start = time.perf_counter()\n"
        "m = jturbo.read_map(sample_path())\n"
        "GREY_BOX = ['canova', 'canova_staged', 'jensen_kristensen', 'mueller', 'zslm', 'ellipse']\n"
        "families = [f for f in GREY_BOX if f in family_names()]\n"
        "print(m, '| families:', ', '.join(families))"),
    nbf.v4.new_code_cell(
        "fits, rows = {}, []\n"
        "for name in families:\n"
        "    fam = jturbo.compressor.get_family(name)\n"
        "    direction = 'II' if 'II' in fam.directions else 'I'\n"
        "    fits[name] = fit = jturbo.fit(m, family=name, direction=direction)\n"
        "    for r in in_map_metrics(fit, m):\n"
        "        rows.append({'family': name, 'direction': direction, 'converged': fit.converged, **r})\n"
        "metrics = pd.DataFrame(rows)\n"
        "print(metrics.round(3).to_string(index=False))"),
    nbf.v4.new_code_cell(
        "speeds_extra = [20000.0, 35000.0]\n"
        "n = len(fits)\n"
        "fig, axes = plt.subplots((n + 2) // 3, 3, figsize=(15, 4.6 * ((n + 2) // 3)), squeeze=False)\n"
        "for ax, (name, fit) in zip(axes.ravel(), fits.items()):\n"
        "    plot_compressor_map(m, ax=ax, efficiency_contours=False, legend=False, title=name, mark_peak=False)\n"
        "    shade_extrapolated_region(ax, m)\n"
        "    if 'II' in fit.family.directions:\n"
        "        fitted = [(s, d['mass_flow'], d['pressure_ratio']) for s in m.line_speeds\n"
        "                  for d in [fit.speed_line(s, flow_max=1.1 * m.mass_flow.max())]]\n"
        "        extra = [(s, d['mass_flow'], d['pressure_ratio']) for s in speeds_extra\n"
        "                 for d in [fit.speed_line(s, flow_max=1.1 * m.mass_flow.max())]]\n"
        "    else:  # Model I: flow along a pressure-ratio sweep\n"
        "        def line(s):\n"
        "            pr = np.linspace(1.0, 1.05 * m.pressure_ratio.max(), 80)\n"
        "            return (s, fit.predict_mass_flow(np.full_like(pr, s), pr), pr)\n"
        "        fitted = [line(s) for s in m.line_speeds]\n"
        "        extra = [line(s) for s in speeds_extra]\n"
        "    plot_speed_lines(ax, fitted, label=False, style={'color': 'tab:red', 'linewidth': 1.2})\n"
        "    plot_speed_lines(ax, extra, extrapolated=True, style={'color': 'tab:blue'})\n"
        "    ax.set_xlim(0, 1.1 * m.mass_flow.max()); ax.set_ylim(0.9, 1.08 * m.pressure_ratio.max())\n"
        "for ax in axes.ravel()[n:]:\n"
        "    ax.set_visible(False)\n"
        "fig.tight_layout()\n"
        "plt.show()"),
    nbf.v4.new_markdown_cell(
        "## Extrapolation to 20 krpm and zero flow (spec 02 §2.8)\n\n"
        "Each check is a number with a documented threshold (`jturbo.lab.sanity`)."),
    nbf.v4.new_code_cell(
        "sanity = []\n"
        "for name, fit in fits.items():\n"
        "    for r in sanity_scores(fit, m, speed_min=20000.0):\n"
        "        sanity.append({'family': name, 'check': r['check'], 'value': r['value'], 'passed': r['passed']})\n"
        "sanity = pd.DataFrame(sanity)\n"
        "print(sanity.pivot_table(index='check', columns='family', values='passed', aggfunc='first').to_string())\n"
        "print(f'notebook ran in {time.perf_counter() - t_start:.1f} s')"),
]
nb = nbf.v4.new_notebook(cells=cells, metadata={"kernelspec": {"name": "python3", "display_name": "Python 3",
                                                                "language": "python"}})
nbf.write(nb, "notebooks/compressor_families.ipynb")
