site_name: shapeball
site_description: Simulation and hardware suite for rolling balls on soft shape displays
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

# docs/hooks.py adds benchmarks/results/ (figures and result tables), agents/README.md and CHANGELOG.md to the
# site at build time, so the docs quote the files the benchmarks write instead of copies of them.
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py

markdown_extensions:
  - tables
  - admonition
  - attr_list
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true

validation:
  nav:
    omitted_files: info
    not_found: warn
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Using the environments:
      - Units: units.md
      - Environments: environments.md
      - Several balls: multi-ball.md
      - Evaluating policies: evaluation.md
  - Physics and backends:
      - The physical model: physics.md
      - Thousands of worlds (analytic backend): analytic.md
      - Matching the simulator to your display: calibration.md
  - Controllers:
      - The APF reference policy: apf.md
      - RL agents: rl.md
      - "RL agents: training details": agents.md
  - Hardware:
      - The physical display: hardware.md
      - Connect your display: connect-your-display.md
      - Wire protocol v1: hardware-protocol.md
  - Results:
      - Benchmarks: benchmarks.md
      - Reproducing the paper: reproducing.md
  - Extending shapeball: extending.md
  - Security: security.md
  - Versioning: versioning.md
  - Changelog: changelog.md
  - API reference:
      - shapeball_env: api/shapeball_env.md
      - Environments and tasks: api/envs.md
      - Displays and backends: api/displays.md
      - Evaluation: api/evaluation.md
      - Hardware: api/hardware.md
      - APF baseline: api/apf.md
      - RL agents: api/agents.md
