# The regq docs site: `pip install -e ".[docs]"`, then `mkdocs serve` or `mkdocs build --strict`.
site_name: regq
site_description: Continuous control from a reference actor and reward at once
docs_dir: docs
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The racing env: racing-env.md
  - Many cars at once: vector-env.md
  - Graded references and v1: racing_references.md
  - Labels and references: labels.md
  - The agent: agent.md
  - Evaluation with confidence intervals: evaluation.md
  - Run reports: reports.md
  - Regularised DDPG (MuJoCo): mujoco.md
  - Datasets (Minari): datasets.md
  - Results:
      - results/index.md
      - The benchmark: results/benchmark.md
      - The state track, a first look: results/state-track.md
      - Evaluation protocol and noise floor: results/evaluation-protocol.md
      - Graded references (measured): results/graded-references.md
      - Peer recipes: results/peer-recipes.md
      - Peers on v0: results/peers-v0.md
      - The RL stage on v0: results/rl-stage-v0.md
      - The paper preset: results/paper-preset.md
      - MuJoCo, the paper's Fig. 6: results/mujoco-fig6.md
      - Videos: results/videos.md
  - Benchmarks: benchmarks.md
  - Design: design.md
  - API reference:
      - api/index.md
      - regq_envs: api/regq_envs.md
      - regq_envs.racing: api/regq_envs.racing.md
      - regq_agent: api/regq_agent.md
      - regq_agent.racing: api/regq_agent.racing.md
      - regq_agent.mujoco: api/regq_agent.mujoco.md
      - regq_agent.experiments: api/regq_agent.experiments.md

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - tables
  - attr_list
  # <details markdown="1">: the results pages fold their history, read on GitHub too
  - md_in_html
  - toc:
      permalink: true
      # GitHub's anchors, so that a link with an anchor works on GitHub and in the site alike.
      slugify: !!python/object/apply:pymdownx.slugs.slugify {kwds: {case: lower}}
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            extensions:
              - docs/hooks.py:DoctestFences
            docstring_style: google
            docstring_options:
              # The docstrings document parameters that share a meaning on one line
              # ("low, high: the action bounds"), which griffe reads as one unknown name.
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
