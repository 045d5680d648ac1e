# API documentation of chester_qp, built from its docstrings (numpy style):
#   pip install -e ".[docs]" && mkdocs build --strict   (the site goes to site/)
#   mkdocs serve                                         (live preview)
site_name: chester_qp
site_description: QP-based task-priority control of legged robots, built around Chester the snowboarding SpotMicro
site_dir: site
docs_dir: docs
strict: true
# The extension that reads the docstrings' reST is not a page.
exclude_docs: |
  griffe_rst.py

theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
    - navigation.top
    - toc.follow
  palette:
    - media: "(prefers-color-scheme: light)"
      scheme: default
      toggle:
        icon: material/weather-night
        name: Dark mode
    - media: "(prefers-color-scheme: dark)"
      scheme: slate
      toggle:
        icon: material/weather-sunny
        name: Light mode

nav:
  - Home: index.md
  - Guides:
      - Adding a task: guides/adding-a-task.md
      - Adding a constraint: guides/adding-a-constraint.md
      - Inequality tasks and collision avoidance: guides/inequalities-and-collisions.md
  - API:
      - Overview: api/index.md
      - Robot: api/robot.md
      - Tasks: api/tasks.md
      - Constraints: api/constraints.md
      - Controller: api/controller.md
      - Solvers: api/solvers.md
      - Scenarios and rollouts: api/scenarios.md
      - Browser viewer: api/viewer.md
      - Sweeps and tuning: api/sweep.md
      - Errors: api/errors.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  # The docstrings write maths as reST (:math:`...` and .. math::); docs/griffe_rst.py
  # turns it into \( \) and \[ \], which arithmatex hands to MathJax.
  - pymdownx.arithmatex:
      generic: true
      inline_syntax: [round]
      block_syntax: [square, begin]

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            docstring_section_style: table
            # reST roles and maths in the docstrings, as Markdown (see the file).
            extensions:
              - docs/griffe_rst.py
            show_root_heading: true
            show_root_full_path: false
            show_root_toc_entry: true
            show_source: false
            show_bases: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
