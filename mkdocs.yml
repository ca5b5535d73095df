site_name: corojax
site_description: Differentiable co-rotational finite elements (3D beams, co-rotated solids) in JAX
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    - scheme: default

nav:
  - Home: index.md
  - User guide:
      - Scenes and scene files: guide/scenes.md
      - Statics: guide/statics.md
      - Dynamics: guide/dynamics.md
      - Gradients: guide/gradients.md
      - Batches: guide/batches.md
      - Solids: guide/solids.md
      - Robustness: guide/robustness.md
      - Command line: guide/cli.md
  - Notebooks: []  # filled by docs/hooks.py from notebooks/*.ipynb
  - API reference: api.md

hooks:
  - docs/hooks.py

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
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: false
            separate_signature: true
            members_order: source
            heading_level: 2

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
