site_name: prrucal
site_description: Kinematic calibration of a 3-PRRU parallel manipulator measured with a laser tracker
docs_dir: docs
exclude_docs: |
  hooks/
  machine_drawing.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
    - search.highlight
nav:
  - Home: index.md
  - Guide: guide.md
  - Tracker files: tracker-files.md
  - Reference:
      - robot.yaml: robot-yaml.md
      - File formats: file-formats.md
      - Commands: commands.md
      - Parameters and statuses: parameters.md
      - Python API: api.md
  - Understanding the results:
      - What the figures mean: figures.md
      - What prrucal refuses: trust.md
      - The model and the method: model.md
      - Simulation and the U-joint study: simulation.md
  - Validation: validation.md
  - Performance: performance.md
  - Architecture: architecture.md
extra_css:
  - stylesheets/extra.css
hooks:
  - docs/hooks/cli_reference.py
  - docs/hooks/docstring_roles.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            separate_signature: true
            show_signature_annotations: true
            heading_level: 4
            docstring_style: sphinx
            members_order: source
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
