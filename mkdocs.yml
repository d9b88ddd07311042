# The documentation site: the README as its home, the pages of docs/, the plug-in API
# from docstrings. CI builds it with `mkdocs build --strict` (every warning an error).
site_name: CAMS
site_description: Cooperative Autonomous Mining System — ALLIANCE robot teams on rough terrain over Eclipse Zenoh
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - admonition
  - attr_list
  - pymdownx.superfences
  - toc:
      permalink: true
      # the anchors GitHub gives the same headings, so one link works in both
      slugify: !!python/object/apply:pymdownx.slugs.slugify
        kwds:
          case: lower
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_root_heading: true
            show_source: false
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Guide: index.md
  - Using CAMS:
      - Mission files: missions.md
      - Running a mission: running.md
      - Live operations: operations.md
      - The operator's console: console.md
      - Across machines: machines.md
      - Clocks: clock.md
      - Reliability: reliability.md
      - Security: security.md
      - Foxglove: foxglove.md
      - Batteries and chargers: batteries.md
      - Bad input: bad-input.md
  - How it works:
      - ALLIANCE: alliance.md
      - Terrain and path search: planning.md
      - Trajectories and tracking (PP): pp.md
      - Contact and traffic: traffic.md
      - Architecture: architecture.md
      - Performance: performance.md
  - Extending CAMS:
      - Behaviour plug-ins: plugins.md
      - Drivers: drivers.md
      - Plug-in API: api.md
      - The bus, for any zenoh client: bus.md
  - Command reference: cli.md
