# The documentation site: `pip install -e '.[docs]' && mkdocs build --strict` (warnings are errors)
site_name: robustmbs
site_description: Robust design of multibody systems under uncertainty
docs_dir: docs
site_dir: site
use_directory_urls: false
strict: true
hooks:
  - mkdocs_hooks.py
theme:
  name: mkdocs
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Overview: tutorials/index.md
      - A model of your own: tutorials/own-model.md
      - A model as a file: tutorials/model-files.md
      - A robust-design case: tutorials/cases.md
      - The uncertainty model: tutorials/uncertainty.md
  - Architecture: architecture.md
  - Running on a cluster: cluster.md
  - Validation record: validation.md
  - Performance record: performance.md
  - API reference:
      - robustmbs.multibody: api/multibody.md
      - robustmbs.models: api/models.md
      - robustmbs.solvers: api/solvers.md
      - robustmbs.stochastic: api/stochastic.md
      - robustmbs.comfort: api/comfort.md
      - robustmbs.design: api/design.md
      - robustmbs.study: api/study.md
  - Changelog: changelog.md
not_in_nav: |
  reference-study/*
validation:
  links:
    absolute_links: ignore
    unrecognized_links: warn
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
markdown_extensions:
  - toc:
      permalink: true
  - admonition
  - tables
  - fenced_code
