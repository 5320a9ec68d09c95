site_name: servonav
site_description: Localization-free visual navigation from a prior model of the scene
repo_url: https://github.com/servonav/servonav
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  *.py
  __pycache__/
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.highlight
markdown_extensions:
  - tables
  - admonition
  - attr_list
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
hooks:
  - docs/hooks.py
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
            members_order: source
            heading_level: 2
nav:
  - Home: index.md
  - Tutorials:
      - The demo: tutorials/demo.md
      - Your own map: tutorials/own-map.md
      - A model from another date: tutorials/another-date.md
      - Teach and repeat: tutorials/teach-repeat.md
      - Flying over MAVLink: tutorials/mavlink.md
      - The Python API: tutorials/python-api.md
  - Reference:
      - Mission file: reference/mission.md
      - Commands and outputs: reference/interface.md
      - Error catalogue: reference/errors.md
      - Python API: reference/api.md
  - Results:
      - results/index.md
  - Design: design.md
