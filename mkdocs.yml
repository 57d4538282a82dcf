site_name: segjax
site_description: Size segregation of bidisperse granular mixtures in a quasi-2D bounded heap, in JAX
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  font: false          # no web fonts: the site builds and reads offline
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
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
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_if_no_docstring: false
            members_order: source
            heading_level: 3
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true
hooks:
  - docs/hooks.py
nav:
  - Home: index.md
  - The model: model.md
  - Numerics: numerics.md
  - Measured accuracy and cost: measurements.md
  - User guide:
      - Install: guide/install.md
      - The command line: guide/cli.md
      - Data format: guide/data-format.md
      - Fitting your own data: guide/fitting.md
      - Phase maps: guide/phase-maps.md
      - float64 and float32: guide/precision.md
      - Several devices or hosts: guide/devices.md
      - Notebooks and live exploration: guide/notebooks.md
  - Where things live: layout.md
  - API reference:
      - Overview: api/index.md
      - Solver: api/solver.md
      - Kinematics and controls: api/kinematics.md
      - Phase maps and critical rates: api/phase.md
      - Fitting: api/fitting.md
      - Plotting and exploration: api/plotting.md
      - Runtime set-up: api/runtime.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
