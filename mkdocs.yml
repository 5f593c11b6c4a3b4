# The manual: `mkdocs build --strict` (run by `make lint`) writes site/ (git-ignored);
# `mkdocs serve` previews it. Pages are in docs/, the API reference in docs/reference/.
site_name: gaintune
site_description: Controller-gain tuning for robot manipulators
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Using gaintune:
      - Studies and scenarios: studies.md
      - Controllers: controllers.md
      - Robustness: robustness.md
      - "Your own robot: from a log to deployed gains": identification.md
      - Deployment on ros2_control: ros2-control.md
      - The paper's cases: paper.md
  - The service:
      - The tuning service and its API: service.md
      - Dashboard: dashboard.md
      - One job on many machines: distributed.md
      - Security: security.md
  - Internals:
      - Architecture and how to extend: architecture.md
      - Performance: performance.md
  - API reference:
      - reference/index.md
      - sim: reference/sim.md
      - tuner: reference/tuner.md
      - ident: reference/ident.md
      - report: reference/report.md
      - api: reference/api.md
      - gaintune: reference/gaintune.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_submodules: true
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
