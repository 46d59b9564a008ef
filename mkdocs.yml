site_name: mabgrasp
site_description: Multi-armed-bandit grasp planning for planar objects under uncertainty
docs_dir: docs
site_dir: site
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
exclude_docs: |
  gen_config_reference.py
  hooks.py
  griffe_mabgrasp.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

hooks:
  - docs/hooks.py

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]
            extensions:
              - docs/griffe_mabgrasp.py:LazyNames
              - docs/griffe_mabgrasp.py:SphinxRoles

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Planning your own object: own-object.md
  - Meshes: meshes.md
  - Uncertainty and configuration: uncertainty.md
  - Configuration fields: config-fields.md
  - Protocols and the reproduction: reproduction.md
  - Datasets and the result store: datasets.md
  - Clusters and jobs: clusters.md
  - Benchmarks: benchmarks.md
  - Testing: testing.md
  - Correlated grasps: correlated.md
  - Physics check: physics.md
  - Design: design.md
  - API reference:
      - Planning: api/planning.md
      - Jobs client: api/client.md
      - Errors: api/errors.md
      - Bandits: api/bandits.md
      - Random streams: api/rng.md
  - Changelog: changelog.md
