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
  - The environment: env.md
  - Extending: extending.md
  - Using it from your code: integration.md
  - Reproducing the tables: reproduce.md
  - Results: results.md
  - Learning: learning.md
  - API reference: api.md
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
