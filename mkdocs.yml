site_name: flightmfsmc
site_description: Model-free sliding mode control (MFSMC) flight-control research testbed
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials: tutorials.md
  - Any aircraft, no tuning: any-aircraft.md
  - The method as implemented: method.md
  - Results:
      - Thesis results: results.md
      - Baselines and mismatch: baselines.md
      - Real-world degradation: degradations.md
  - Using it:
      - Writing a scenario: scenarios.md
      - The JSBSim aircraft: jsbsim.md
      - Sweeps: sweeps.md
      - Bad input, damaged files, interrupts: reliability.md
      - Extending and layout: extending.md
      - Benchmarks: benchmarks.md
  - Reference:
      - Keys: reference/keys.md
      - Python API: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            members_order: source
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
