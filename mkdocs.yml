# The documentation site: `mkdocs build --strict` (install with `pip install -e ".[docs]"`).
# docs/hooks.py adds the README as the home page, the changelog, the notebooks (nav section
# "Notebooks") and the API reference ("API reference"), both before the last nav entry.
site_name: safefly
site_description: A per-tick QP safety filter that keeps an inspection multirotor from hitting things
docs_dir: docs
site_dir: site
exclude_docs: |
  /hooks.py
  /griffe_roles.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocs-jupyter:
      include: ["notebooks/*.ipynb"]
      execute: true
      allow_errors: false
      cache: false
      kernel_name: python3
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          options:
            extensions:
              - docs/griffe_roles.py:SphinxRoles
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            heading_level: 1
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - User guide:
      - guide.md
      - architecture.md
      - filter.md
      - safety.md
      - radar.md
      - model.md
      - scenarios.md
      - cli.md
      - extending.md
      - solvers.md
      - hybrid.md
      - baselines.md
      - demos.md
      - campaigns.md
      - real-drone.md
  - Changelog: changelog.md
