# The documentation site: `mkdocs serve` to read it locally, `mkdocs build --strict` to check it (the test suite
# builds it: tests/test_docs.py). Nothing is hosted; every page is also a Markdown file that reads on its own.
site_name: pinavoid
site_description: On-line obstacle avoidance for kinematically redundant robots, on Pinocchio and coal
docs_dir: docs
strict: true
use_directory_urls: false  # pages as page.html: the built site also opens from the disk, without a server

theme:
  name: material
  font: false  # no web fonts: the site reads offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: light mode}

# the notebooks, the changelog and the repository files the pages link to come from outside docs/
hooks:
  - docs/hooks/repository.py
exclude_docs: |
  hooks/

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            # a few docstrings document two parameters in one line ("lower, upper: ..."): no warning for those
            docstring_options: {warn_unknown_params: false, warn_missing_types: false}
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Your robot: your-robot.md
  - Scenarios:
      - Scenario files: scenarios.md
      - Scenario reference: scenario-reference.md
  - Strategies and the paper: strategies.md
  - Moving world, contact and sensing: moving-world.md
  - Safety: safety.md
  - Speed: speed.md
  - Your own control loop: control-loop.md
  - Sweeps on Dask: sweeps.md
  - Extending pinavoid: extending.md
  - Notebooks:
      - notebooks/index.md
      - notebooks/01_paper_reproduction.md
      - notebooks/02_velocity_vs_force.md
      - notebooks/03_gain_tuning.md
      - notebooks/04_build_your_own_scene.md
      - notebooks/05_your_robot.md
      - notebooks/06_dynamic_world.md
  - Committed results:
      - results.md
      - compare/paper-fig2/comparison.md
      - compare/singular-stress/comparison.md
      - compare/narrow-passage/comparison.md
      - compare/contact-start/comparison.md
      - compare/panda-pole/comparison.md
      - compare/panda-pose-ball/comparison.md
      - compare/panda-fold/comparison.md
      - compare/xarm7-table-wall/comparison.md
      - sweeps/paper-fig2-Kn/sweep.md
      - sweeps/narrow-passage-Kn-Ks/sweep.md
  - API reference: api.md
  - Changelog: changelog.md
