site_name: activeloc
site_description: Active localization of multiple targets from noisy relative measurements, on TorchRL
strict: true
docs_dir: docs
theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - How-to guides:
      - A sensor, reward or planner of your own: extending.md
      - Your own TorchRL algorithm: integration.md
      - Training recipes: training.md
      - GPU: gpu.md
      - Scaling out with Ray: scaling.md
      - Loggers: loggers.md
      - Reproducing the tables: reproduce.md
  - Reference:
      - The environment: env.md
      - Configuration: config.md
      - API: api.md
  - Results: results.md
  - Experiment log: experiment-log.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            heading_level: 2
markdown_extensions:
  - admonition
  - tables
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
validation:
  anchors: warn
