site_name: treesway
site_description: Trees swaying in wind, in real time, with physically based (aerodynamic) branch motion
docs_dir: docs
site_dir: site
use_directory_urls: false

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    primary: green

nav:
  - Home: index.md
  - Guides:
      - Python and notebooks: python.md
      - Physics: physics.md
      - Species: species.md
      - Tree files: tree-format.md
      - Scene files: scene-format.md
      - Rendering: rendering.md
      - Analysis: analysis.md
      - Export: export.md
      - Distributed bake: distributed.md
      - Guarantees: guarantees.md
      - Code layout: layout.md
  - API reference:
      - api/index.md
      - Scene and clips: api/scene.md
      - Renderer: api/render.md
      - Exporters: api/export.md
      - Scene format: api/scenefile.md
      - Notebook helpers: api/notebook.md
      - Parameters and models: api/params.md
      - Analysis: api/analysis.md

hooks:
  - scripts/docs_hooks.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false   # not every parameter is annotated; documented ones still are checked
            extensions:
              - scripts/griffe_roles.py:SphinxRoles
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_bases: true
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: true
            filters: ["!^_"]
            heading_level: 2

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
