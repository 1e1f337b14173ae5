site_name: collidability
site_description: Obstacle avoidance for redundant robot arms with the collidability measure (Choi & Kim), on Pinocchio.
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, navigation.top, content.code.copy, search.highlight]
  palette: {scheme: default, primary: indigo}
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc: {permalink: true}
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.snippets: {base_path: ["."], check_paths: true}
plugins:
  - search
  - gen-files: {scripts: [docs/gen_pages.py]}
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            extensions: [docs/griffe_roles.py:ReSTRoles]
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
exclude_docs: |
  /study/*.py
  /study2/*.py
  /rim_blend/*.py
  /safety/*.py
  /reproduction/*.py
  gen_pages.py
  griffe_roles.py
  **/runs/
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Command line: cli.md
  - Configs: configs.md
  - Outputs and metrics: outputs.md
  - Your own loop: own-loop.md
  - Safety filter and look-ahead: safety.md
  - Obstacle shapes: shapes.md
  - Sweeps and studies: sweeps.md
  - Engines: engines.md
  - Bad inputs: inputs.md
  - How the paper is read: reading.md
  - Examples:
      - examples/index.md
      - examples/panda_crossing.md
      - examples/choi_kim_4link_compare.md
      - examples/mujoco_own_loop.md
      - examples/make_pillar_cloud.md
      - examples/reach_barrier.md
  - Results:
      - Reproduction: reproduction.md
      - Study: study.md
      - Study 2: study2.md
      - Study 3 (shapes): study3.md
      - The rim blend: rim_blend.md
      - Benchmarks: benchmarks.md
  - Architecture: architecture.md
  - API reference:
      - api/index.md
      - api/robot.md
      - api/measures.md
      - api/control.md
      - api/safety.md
      - api/simulation.md
      - api/experiment.md
  - Config reference: reference/config.md
  - Metrics reference: reference/metrics.md
