# The jturbo documentation site: `make docs` serves it, `make docs-build` builds it (strict), `make test`
# builds it after pytest. How it is put together (executed notebooks, generated reference): docs/development.md.
site_name: jturbo
site_description: Turbocharger map fitting and engine system identification in pure, differentiable JAX
docs_dir: docs
site_dir: build/site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.indexes
    - content.code.copy
    - search.highlight

hooks:
  - tools/docs_hooks.py   # executed notebooks from build/notebooks/; reference pages list the modules on disk

plugins:
  - search
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      execute: false          # the notebooks come executed (tests/notebook_run.py, tools/docs_hooks.py)
      include_source: true
      cache_dir: build/mkdocs-jupyter
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - tools/griffe_sphinx_roles.py:SphinxRolesAsCode   # Sphinx roles -> inline code
            # the docstrings are prose with equations; parameter lists are not typed sections
            docstring_style: google
            docstring_options:
              warnings: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            members_order: source
            heading_level: 2
            filters: ["!^_"]
            merge_init_into_class: true

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - guide/index.md
      - "jturbo info": guide/info.md
      - "jturbo plot": guide/plot.md
      - "jturbo convert": guide/convert.md
      - "jturbo import": guide/import.md
      - "jturbo families": guide/families.md
      - "jturbo fit": guide/fit.md
      - "jturbo compare": guide/compare.md
      - "jturbo wiebe": guide/wiebe.md
      - "jturbo actuator": guide/actuator.md
      - "jturbo mvem": guide/mvem.md
      - "jturbo cycle": guide/cycle.md
      - "jturbo engine": guide/engine.md
      - "jturbo optimize": guide/optimize.md
      - "jturbo cache": guide/cache.md
      # a new command gets its page guide/<command>.md here, in the order of `jturbo --help`
      # (docs/development.md, "Adding a command's page")
      - Result folders, --force, interrupts: guide/result-folders.md
      - "--json output": cli_json.md
      - Python API: guide/python.md
  - Lab protocol: lab-protocol.md
  - Model reference:
      - reference/index.md
      - Maps, files, entry points: reference/core.md
      - Files (io): reference/io.md
      - Thermodynamics: reference/thermo.md
      - Compressor families: reference/compressor.md
      - Turbine families: reference/turbine.md
      - Combustion and Wiebe: reference/combustion.md
      - Wastegate actuator: reference/actuator.md
      - Engine cycle: reference/engine.md
      - MVEM: reference/mvem.md
      - Optimisation: reference/optimize.md
      - Lab: reference/lab.md
      - Fitting engine: reference/fitting.md
  - Topics:
      - Physics-informed extrapolation and the families' study: families.md
      - Grey-box accuracy on the canonical maps: compressor_greybox_accuracy.md
      - Identification (Wiebe, actuator, control): identification.md
      - Multi-zone diesel cycle: engine_cycle.md
      - Engine operating point: engine_point.md
      - Mean value engine model: mvem.md
      - Constrained optimisation: optimize.md
      - The fitting engine: fitting.md
      - Scaling batch fits out: scaling.md
  - Formats: formats.md
  - Performance: performance.md
  - Architecture:
      - Layers and data flow: architecture.md
      - Fitting engine contract: fitting_contract.md
      - Adding a family (example): example_family.md
  - Notebooks:
      - Compressor grey boxes: notebooks/compressor_families.ipynb
      - Data-driven compressor families: notebooks/data_driven_families.ipynb
      - Extrapolation lab: notebooks/extrapolation_lab.ipynb
      - Turbine families: notebooks/turbine_families.ipynb
      - Wiebe identification: notebooks/wiebe_identification.ipynb
      - Wastegate actuator: notebooks/wastegate_actuator.ipynb
      - MVEM boost loop: notebooks/mvem_boost_loop.ipynb
      - Multi-zone diesel cycle: notebooks/multizone_diesel.ipynb
      - Engine operating point: notebooks/engine_operating_point.ipynb
      - Calibration optimisation: notebooks/calibration_optimisation.ipynb
  - Notes:
      - notes/index.md
      - MLS family: notes/compressor_mls.md
      - MLP family: notes/compressor_mlp.md
      - Compressor physics, buckets, ZSLM: notes/compressor_families.md
      - Turbine families: notes/turbine_families.md
      - Lab degenerate statuses: notes/lab_degenerate_statuses.md
      - Fit memory: notes/fit_memory.md
      - Engine cycle: notes/engine_cycle.md
      - Engine cycle gradients, integrator (2026-12-22): notes/2026-12-22-cycle-integrator.md
      - Engine operating point: notes/engine_point.md
      - MVEM / VEP4: notes/mvem_vep4.md
      - MVEM transients, loop, benchmark: notes/mvem.md
      - Constrained optimiser: notes/optimize.md
      - Calibration studies: notes/optimize_studies.md
      - Latency (2026-12-22): notes/2026-12-22-latency.md
      - Actuator on unknown plants (2026-12-22): notes/2026-12-22-actuator-flexible.md
      - Prediction bands (2026-12-22): notes/2026-12-22-prediction-bands.md
      - Family contract (2026-12-22): notes/2026-12-22-family-contract.md
      - Guard tests (2026-12-22): notes/2026-12-22-guard-tests.md
      - Suite time (2026-12-22): notes/2026-12-22-suite-time.md
      - XLA crash, the memory-map limit (2026-12-22): notes/2026-12-22-xla-crash.md
      - Solver options, pool, padding, caches (2026-12-22): notes/2026-12-22-architecture.md
      - Data copy: notes/data_copy.md
      - Wastegate Dahl refit: notes/wastegate_dahl_refit.md
      - Docs build time: notes/docs_build.md
  - Development:
      - Tests and the docs site: development.md
