site_name: fsi-knot
site_description: First-principles fluid-structure reference solver for soft microfluidic hydraulic knots
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - toc.follow
    - search.highlight
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - attr_list
  - admonition
  - md_in_html
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Using fsi-knot:
      - Commands and make targets: usage.md
      - Studies and what they answer: studies.md
      - Command line: cli.md
      - The results file: results.md
  - Models:
      - models/index.md
      - Geometry and meshes: models/geometry.md
      - Reduced model: models/reduced.md
      - Membrane: models/membrane.md
      - "Fluid: ducts, Stokes, lubrication": models/fluid.md
      - Navier–Stokes: models/navier-stokes.md
      - "Unsteady Navier–Stokes": models/unsteady.md
      - Ports, network, knots, junction law: models/network.md
      - Compliant walls: models/walls.md
      - Coupling: models/coupling.md
      - Validity: models/validity.md
      - Calibration: models/calibration.md
      - Speed and accuracy: models/speed-accuracy.md
  - Verification:
      - What the tests verify: verification.md
      - The paper's experiments: experiments.md
      - "Measured results (generated)": generated/measured.md
  - Maintainers:
      - Architecture: architecture.md
      - Performance: performance.md
  - API reference:
      - api/index.md
      - core: api/core.md
      - results: api/results.md
      - reduced: api/reduced.md
      - coupled: api/coupled.md
      - analysis: api/analysis.md
      - study: api/study.md
      - report and figures: api/report.md
