# The documentation site, built from this repository alone (no network at build time):
#   pip install -e '.[docs]' && mkdocs build --strict      (or: mkdocs serve)
# tests/test_docs.py builds it the same way, so `python -m pytest` (and .ci/run) checks it.
site_name: dipolarnav
site_description: >-
  Dipolar navigation functions and discontinuous feedback for a 3D nonholonomic vehicle:
  field, control law, simulation, figures.
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false            # system fonts: nothing fetched from Google Fonts, at build or view
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

plugins:
  - search               # lunr, built offline; material's social and privacy plugins stay off
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]   # read statically by griffe: building imports nothing of the package
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
            # Lists, not tables: a table's default column would give "k, eps : float" (a
            # numpydoc group) the first name's default; the signature shows the true ones.
            docstring_section_style: list

markdown_extensions:
  - tables
  - admonition
  - attr_list
  - md_in_html
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:   # --8<-- "examples/paper.toml": the example files shown as they are
      base_path: ["."]
      check_paths: true

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

# Pages. Add new pages here.
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The paper reproduced: paper.md
  - Your own world:
      - Scenario files: scenario-files.md
      - Is k large enough?: critical-points.md
      - What a run reports: runs.md
      - Control laws and input bounds: laws.md
  - Sweeps and clusters:
      - Sweeps: sweeps.md
      - "Random worlds: the benchmark sweeps": random-worlds.md
  - "Fleets": fleet.md
  - Figures: figures.md
  - The mathematics: mathematics.md
  - Speed and numerics: speed.md
  - How it is tested: testing.md
  - Architecture: architecture.md
  - API reference: api.md

hooks:
  - docs/_hooks/rst_roles.py

exclude_docs: |
  _hooks/
