site_name: adaptarm
site_description: Adaptive neural-network control of robot manipulators in task space (Ge, Hang & Woon 1997)
docs_dir: docs
theme:
  name: material
  features: [navigation.sections, content.code.copy]
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
validation:
  # links from the guides to files outside docs/ (configs/, examples/, tests/) are the repository's
  links:
    not_found: info
    unrecognized_links: info
    anchors: info
nav:
  - Home: index.md
  - Guides:
      - Configuration: config.md
      - Python API: api.md
      - Robots: robots.md
      - Trajectories: trajectories.md
      - Controllers: controllers.md
      - Learning: learning.md
      - Guaranteed bounds: bounds.md
      - Tuning and margins: tuning.md
      - Robustness: robustness.md
      - Speed: speed.md
      - C export: export.md
      - Architecture: architecture.md
      - Testing: testing.md
      - Mutation testing: mutation.md
  - Reference:
      - Controllers: reference/controllers.md
      - Networks: reference/networks.md
      - Robots: reference/robots.md
      - References: reference/references.md
      - Simulation: reference/simulation.md
      - Analysis: reference/analysis.md
      - Experiments: reference/experiments.md
