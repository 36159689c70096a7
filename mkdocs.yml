# The documentation site: `make docs` builds it into site/ (git-ignored) with
# `mkdocs build --strict`, so a broken link or a missing API reference fails the build.
site_name: jaxquad
site_description: JAX-vectorised batch simulator of a quadrotor under super-twisting sliding-mode control
docs_dir: docs
site_dir: site
strict: true
repo_name: jaxquad

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

# generated pages (docs/hooks/generated.py): one per spec kind from the spec code, one per
# example from examples/*.py; nothing is written into docs/
hooks:
  - docs/hooks/generated.py

exclude_docs: |
  hooks/

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # the docstrings name parameters in groups ("a, b: ...") and leave types to the
            # signatures: no warning for either
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: false

markdown_extensions:
  - admonition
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

nav:
  - Home: index.md
  - Quick start: quickstart.md
  - Tasks:
      - Simulate one vehicle: simulate.md
      - Sweeps: sweeps.md
      - Study folders: study-folders.md
      - Gain tuning: tuning.md
      - Which controller? compare: compare.md
      - Worst cases and certificates: falsify.md
      - Realism and vehicles: realism-and-vehicles.md
      - Clusters with Dask: clusters.md
      - Reproducibility, CI and memory: reproducibility.md
  - Examples:
      - A robustness heatmap: examples/robustness_heatmap.md
      - Tuning and flying: examples/tune_and_fly.md
      - A gradient through a rollout: examples/gradient_check.md
  - Spec reference:
      - Sweep specs: specs/sweep.md
      - Tuning specs: specs/tune.md
      - Comparison specs: specs/compare.md
      - Falsification specs: specs/falsify.md
      - Settable keys: specs/keys.md
  - The model:
      - Model and controller: model.md
      - Conventions: conventions.md
      - Controllers: controllers.md
      - Flight realism: realism.md
      - Vehicles: vehicles.md
  - API reference:
      - Simulation: api/simulation.md
      - Parameters: api/parameters.md
      - Studies: api/studies.md
      - Tuning: api/tuning.md
      - Paired comparisons: api/paired.md
