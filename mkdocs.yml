site_name: halfcar-gym
site_description: Nonlinear half car with MR dampers on a random road, as Gymnasium environments
docs_dir: docs
site_dir: site
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
exclude_docs: |
  _hooks.py
  results/nsga/compare.py
  results/reproduction/summary.md
  results/reproduction/paper_choices.md
hooks:
  - docs/_hooks.py
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
  - pymdownx.arithmatex:        # $...$ and $$...$$ typeset by MathJax
      generic: true
extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-chtml.js
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [build/api-src]      # written by docs/_hooks.py
          options:
            docstring_style: null
            extensions: [docs/_hooks.py:UnitBrackets]
            show_source: false
            show_root_heading: true
            show_submodules: false
            members_order: source
            heading_level: 2
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started:
      - Set-up and first steps: getting_started.md
      - Command line: cli.md
      - Architecture: architecture.md
  - Environments:
      - Overview: environments.md
      - HalfCarMR-v0: envs/HalfCarMR-v0.md
      - HalfCarActive-v0: envs/HalfCarActive-v0.md
      - "The vehicle family: quarter and full car": vehicles.md
      - QuarterCarMR-v0: envs/QuarterCarMR-v0.md
      - QuarterCarActive-v0: envs/QuarterCarActive-v0.md
      - FullCarMR-v0: envs/FullCarMR-v0.md
      - FullCarActive-v0: envs/FullCarActive-v0.md
      - The world beyond the paper: world.md
      - Physical limits: limits.md
      - Ride comfort (ISO 2631-1): comfort.md
  - Policies: policies.md
  - Analysis and the classical laws:
      - Analysis: analysis.md
      - Full benchmark table: benchmark.md
      - NSGA-II coding: nsga_coding.md
  - Benchmark and robustness:
      - The top of the benchmark: benchmark_top.md
      - Robustness: robustness.md
      - "Stored: top, share": results/top/share.md
      - "Stored: top, paired": results/top/paired.md
      - "Stored: top, all cells": results/top/benchmark.md
      - "Stored: robustness": results/robustness/robustness.md
      - "Stored: robustness, transient": results/robustness/robustness_transient.md
      - "Stored: robustness, nominal cells": results/robustness/benchmark.md
  - Learned agents:
      - Training agents: training.md
      - Benchmark with the learned agents: benchmark_learned.md
      - Research log: learned_agents.md
  - The paper:
      - Reproduction: paper.md
      - Unstated choices and verdicts: paper_choices.md
      - "Stored: reproduction report": results/reproduction/report.md
      - Model notes and corrections: model_notes.md
  - Performance: performance.md
  - API reference:
      - api/support.md
      - api/physics.md
      - api/analysis.md
      - api/control.md
      - api/envs.md
      - api/registry.md
      - api/baselines.md
      - api/agents.md
      - api/evaluation.md
      - api/paper.md
      - api/cli.md
