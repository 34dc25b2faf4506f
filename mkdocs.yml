# The documentation site: `pip install -e ".[docs]"`, then `mkdocs serve` (live preview at
# http://127.0.0.1:8000) or `mkdocs build --strict` (writes ./site, git-ignored; a warning fails
# the build, as in tests/test_docs.py). The pages are docs/*.md; the API reference (docs/api/)
# is rendered by mkdocstrings from the docstrings; the notebooks (docs/notebooks links to
# ../notebooks) are rendered by mkdocs-jupyter with their stored outputs, not re-executed.
site_name: gearjax
site_description: Nonlinear gear dynamics in JAX (Dyk, Krupa, Osiński 1994, and beyond)
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.highlight

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      execute: false
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            # The docstrings are Markdown with **Arguments:** / **Returns:** sections
            # (equinox/diffrax style), not Google or NumPy sections: render them as written.
            docstring_style: null
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: README.md
  - Models: models.md
  - Your own model: user_models.md
  - Integration: integration.md
  - Lane engine: engine.md
  - Sweeps: sweep.md
  - Periodic orbits: shooting.md
  - Steady-state sensitivities: sensitivity.md
  - Bifurcation curves and grazing: bifurcation_curves.md
  - Lyapunov exponents: lyapunov.md
  - Fitting: fit.md
  - Data format: data.md
  - Command line: cli.md
  - Physical gear pairs: physical.md
  - Dynamic factor curves: dynamic_factor.md
  - Testing: testing.md
  - Results:
      - The paper's claims: paper_claims.md
      - Realistic gears: realistic_gears.md
      - Gears on flexible bearings: bearing_model.md
      - Bearing clearances and chaos: bearing_regime_map.md
      - K_v beside ISO 6336-1: dynamic_factor_iso.md
      - Profile relief by gradient: relief_design.md
  - Notebooks:
      - Orbits and continuation: notebooks/orbits_and_continuation.ipynb
      - From a gear pair: notebooks/gear_pair_to_model.ipynb
      - Sweeps and regime maps: notebooks/sweeps_and_regime_maps.ipynb
      - Fitting transmission error: notebooks/fitting_transmission_error.ipynb
      - Your own model (bilinear oscillator): notebooks/user_model_bilinear.ipynb
  - API reference:
      - api/index.md
      - Models: api/models.md
      - Integration: api/integration.md
      - Sweeps and regimes: api/sweeps.md
      - Orbits and continuation: api/orbits.md
      - Lyapunov exponents: api/lyapunov.md
      - Dynamic loads and design: api/design.md
      - Data and fitting: api/fitting.md
      - Gear pairs and the paper: api/paper.md
      - Plots: api/plots.md
      - Status and devices: api/status.md
