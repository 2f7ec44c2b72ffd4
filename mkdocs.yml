site_name: torch_sfa
site_description: Slow Feature Analysis for PyTorch, and the learning system of a thesis on slowness for reinforcement learning
docs_dir: docs
strict: true
watch: [torch_sfa, examples]
# --strict turns every one of these into an error: a broken link, anchor or page fails CI
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
      dedent_subsections: true

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_if_no_docstring: false
            inherited_members: true

nav:
  - Home: index.md
  - User guide:
      - What SFA is: guide/sfa.md
      - Fitting layers and stacks: guide/fitting.md
      - Slow features in a torch model: guide/torch_model.md
      - Environments and collect: guide/envs.md
      - FEM and the hill climber: guide/optimizers.md
      - The learning system (train.py): guide/train.md
      - Hierarchical SFA and real environments: guide/hsfa.md
      - Online SFA and drifting tasks: guide/online.md
      - Coming from MDP: guide/mdp.md
  - API reference:
      - torch_sfa: api/torch_sfa.md
      - torch_sfa.layers: api/layers.md
      - torch_sfa.stacks: api/stacks.md
      - torch_sfa.hsfa: api/hsfa.md
      - torch_sfa.fitting: api/fitting.md
      - torch_sfa.online: api/online.md
      - torch_sfa.analysis: api/analysis.md
      - torch_sfa.envs: api/envs.md
      - torch_sfa.optim: api/optim.md
      - torch_sfa.rl: api/rl.md
      - torch_sfa.experiment: api/experiment.md
  - Design:
      - Architecture: architecture.md
      - Interfaces: interfaces.md
  - Results:
      - Results: results.md
      - SFA tables: results_sfa.md
      - Figure 4.9 (reduced budget): results_fig4_9.md
      - RL (short runs): results_rl.md
