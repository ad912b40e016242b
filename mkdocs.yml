# The documentation site: `mkdocs build --strict` (pip install -e ".[docs]"). The environment
# pages are generated at build time from vsenvs.catalog's declarations (docs/gen_envs.py), the
# API pages from the docstrings (mkdocstrings); the rest is the Markdown of docs/.
site_name: vsenvs
site_description: MuJoCo visual-servoing environments for Gymnasium, with the classical controllers of their papers as policies
repo_url: https://github.com/vsenvs/vsenvs
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  gen_envs.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
plugins:
  - search
  - gen-files:
      scripts:
        - docs/gen_envs.py
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            merge_init_into_class: true
            show_if_no_docstring: false
            filters: ["!^_"]
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js
nav:
  - Home: README.md
  - Environments: environments.md
  - Contexts: contexts.md
  - Examples: examples.md
  - Architecture: architecture.md
  - "Vector envs and SB3": vector.md
  - Conventions: conventions.md
  - "Paper 000: PBVS": paper000.md
  - "Paper 001: cable robot": paper001.md
  - "Paper 002: 3-D IBVS": paper002.md
  - API:
      - controllers: api/controllers.md
      - vsenvs: api/vsenvs.md
