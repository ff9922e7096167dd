site_name: SimCARS for Python
site_description: >-
  Causal explanations of vehicle interactions in recorded drone traffic through a structural causal model,
  behind Gymnasium / PettingZoo APIs.
docs_dir: docs
site_dir: build/site          # build/ is ignored by git
strict: true
exclude_docs: |
  _hooks/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - toc.follow
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo

nav:
  - Home: index.md
  - The method: method.md
  - Datasets: datasets.md
  - Deviations from the reference: deviations.md
  - SimCARS v1: simcars-v1.md
  - Benchmarks: benchmarks.md
  - API reference:
      - simcars.replay: api/replay.md
      - simcars.envs: api/envs.md
      - simcars.analysis: api/analysis.md

hooks:
  - docs/_hooks/api_sources.py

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
  - pymdownx.superfences

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            members_order: source
            show_source: false
            show_submodules: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            heading_level: 2
            filters: ["!^_"]

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
