# The docs site: `make docs` (= mkdocs build --strict, into site/). Warnings are errors, so a
# broken link, a docstring griffe cannot parse, a nav entry without its file, a guide left out
# of the nav, or a tutorial cell that raises all fail the build.
site_name: biobalance
site_description: >-
  The gain-scheduled PD muscle controller of "Design and Implementation of Balance Control in
  a Humanoid Robot", simulated on a MuJoCo robot and driven on the paper's servos.
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: { icon: material/weather-night, name: Dark mode }
    - scheme: slate
      toggle: { icon: material/weather-sunny, name: Light mode }

# Keeps the docstrings' "[unit] [source]" brackets literal (see the file).
hooks:
  - docs/api/hooks.py
exclude_docs: |
  *.py

validation:
  nav:
    # A guide added to docs/ must also get a nav entry below: left out, the build fails and
    # names it (rather than the page existing unreachable).
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    # Guides link to the repository's files (../examples/..., ../src/...): those are not pages.
    unrecognized_links: info

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details

plugins:
  - search
  - mkdocs-jupyter:
      # The tutorial is committed without outputs and executed on every build, so its
      # figures always show what the code does now (and a cell that fails fails the build).
      execute: true
      allow_errors: false
      cache: false  # its cache is keyed by the notebook alone: a package edit would not rerun it
      include_source: true
      include: ["tutorial.ipynb"]
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_submodules: true
            filters: public
            members_order: source
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_if_no_docstring: false
            heading_level: 2

nav:
  - Home: index.md
  - Tutorial: tutorial.ipynb
  # Tutorial, how-to guides (a task), explanation (why it is so), reference (what it is).
  - How-to guides:
      - Robot files: robot.md
      - Watch a run in Rerun: rerun.md
      - Runs as data (pandas): data.md
      - Sweeps and tuning: sweep.md
      - Sweeps and tuning on a cluster (Dask, SLURM): cluster.md
      - Gymnasium environments: gym.md
      - On the robot (hardware): hardware.md
      - Sim-to-real (identify): sim-to-real.md
  - Explanation:
      - The model: model.md
      - Reproducing the paper: reproduce.md
      - Why the robot kicked (diagnose): diagnose.md
      - The actuator twin: twin.md
      - Making the robot stand (realisations): realisations.md
      - The compliant robot (balanced by the controller): compliant-robot.md
      - Architecture: architecture.md
  - Reference:
      - Conventions (axes, signs, units): conventions.md
      - The environment (lock, versions): environment.md
      - Testing (goldens, mutation testing): testing.md
  - API reference:
      - api/index.md
      - biobalance: api/biobalance.md
      - config: api/config.md
      - control: api/control.md
      - trajectory: api/trajectory.md
      - sim: api/sim.md
      - analysis: api/analysis.md
      - io: api/io.md
      - report: api/report.md
      - experiments: api/experiments.md
      - hardware: api/hardware.md
      - envs: api/envs.md
      - cli: api/cli.md
