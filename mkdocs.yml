site_name: metachron
site_description: >-
  Hydrodynamic synchronization and metachronal waves in arrays of beating flagella
  (Wakahara & Uchida): simulation, observables, ensembles and phase reduction.
docs_dir: docs
site_dir: site
strict: true

hooks:
  - docs/hooks/cli_help.py
exclude_docs: |
  hooks/

theme:
  name: material
  font: false          # no web fonts: the site works offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocs-jupyter:        # examples/notebooks/, linked into docs/notebooks/, run at build time
      include: ["notebooks/*.ipynb"]
      execute: true
      allow_errors: false
      kernel_name: python3
      include_source: true
      include_requirejs: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            show_if_no_docstring: false

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - User guide:
      - The model and its parameters: guide/model.md
      - Numerical schemes: guide/schemes.md
      - Run files: run-file.md
      - Observables: guide/observables.md
      - Ensembles: guide/ensembles.md
      - Parameter sweeps: guide/sweeps.md
      - Phase reduction: guide/phase-reduction.md
      - Phase-model tools: guide/phase-model.md
      - Noise, disorder and asymmetry: guide/robustness-model.md
      - Lattices and 2D carpets: guide/carpets.md
      - Reproducing the figures: guide/figures.md
      - Command line: guide/cli.md
      - The paper's figures, recomputed: reproduction/index.md
      - Reproduction report: reproduction/report.md
      - Theory against simulation: theory.md
      - Theory report (generated tables): theory_report.md
      - "Robustness: noise, disorder, asymmetry": robustness.md
      - Exact twisted states at finite coupling: finite-coupling.md
      - Chevrons of open chains as periodic orbits: chevrons.md
      - "2D carpets: states, waves and the phase model": carpets.md
      - Benchmarks: benchmarks.md
      - Reliability and fault injection: reliability.md
  - Notebooks:
      - A tour - one run: notebooks/01_tour.ipynb
      - An ensemble and its histograms: notebooks/02_ensemble.ipynb
      - Phase reduction and phase model: notebooks/03_phase_reduction.ipynb
      - A sweep and its phase diagram: notebooks/04_sweep.ipynb
  - API reference:
      - Parameters and configuration: api/params.md
      - Model and operators: api/model.md
      - Time-steppers: api/schemes.md
      - Simulation and files: api/simulate.md
      - Observables: api/observables.md
      - Ensembles: api/ensemble.md
      - Sweeps: api/sweep.md
      - Phase reduction: api/phase-reduction.md
      - Phase model and theory: api/phase-model.md
      - Lattices and carpets: api/lattice.md
      - Finite coupling: api/finite.md
      - Plotting: api/plotting.md
      - Reproduction: api/reproduce.md
