# The documentation site: `make docs` builds it with --strict into site/ (not committed).
site_name: wdcmm-qp
site_description: >-
  Coordinated motion planning of wheeled mobile manipulators: the WDCMM scheme (paper eq. (4)) in
  closed form and as an exact QP with limits.
docs_dir: docs
site_dir: site
# Pages open from the file system too (wdcmm-qp docs --open): links end in .../index.html.
use_directory_urls: false

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  # The derivations live beside the formulation files they derive (formulations/*.md, installed
  # with them); docs/derivations/ includes them, so there is one copy.
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            # the docstrings' Sphinx roles (:class:`...`) as code spans
            extensions: [docs_ext/sphinx_roles.py]
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true

validation:
  nav:
    omitted_files: warn   # every page of docs/ is in the nav below (--strict makes this an error)

exclude_docs: |
  __init__.py

# Every page of docs/, in reading order (tests/test_docs_site.py checks that none is missing).
nav:
  - Home: index.md
  - Using wdcmm-qp:
      - The library: usage.md
      - Commands: commands.md
      - Formulations: formulations.md
      - Trajectories: trajectories.md
      - Robots: robots.md
      - Extending: extending.md
      - Architecture: architecture.md
  - The model and the paper:
      - Model: model.md
      - Reproduction: reproduction.md
      - Readings: readings.md
  - Measured:
      - Velocity limits: constrained.md
      - Certificates: certificates.md
      - Planning and capacity damping: planning.md
      - Predictive WDCMM (MPC): mpc.md
      - Acceleration level: acceleration.md
      - Physics plant (MuJoCo): physics.md
      - Sweeps: sweeps.md
      - Trajectory suite: suite.md
      - Solver benchmark: benchmark.md
      - Tracking-first step time: benchmark-priority.md
      - Performance: performance.md
      - Reliability: reliability.md
      - Replays: replay.md
  - Derivations:
      - Eq. (4) as a QP: derivations/qp.md
      - Acceleration level: derivations/acceleration.md
      - The predictive law: derivations/mpc.md
  - API reference: api.md
