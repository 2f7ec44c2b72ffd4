# Hierarchical SFA (torch_sfa.hsfa): receptive-field levels of the thesis block (noise,
# SFA, quadratic expansion, SFA; weights shared over positions), then a flat top, for
# frames too large for flat SFA (100x100 to 200x200).  image_shape comes from the task.
# The policy gets the k slowest outputs, standardized.
defaults:
  - features_schema
  - /stack/hsfa_stack_schema@stack
  - _self_
name: hsfa
source: frames
k: 8
select: slowest
standardize: true
rl_noise_std: 0.0
stack:                # null values: hsfa_stack's defaults (docs/architecture.md, docs/results.md)
  _target_: torch_sfa.stacks.hsfa_stack
  out_features: 32
  field: null         # level-1 field side in pixels (null: a tenth of the image side, >= 10)
  stride: null        # level-1 field spacing (at most; the last field is flush with the border)
  level_field: null   # higher levels: field side in cells of the grid below
  level_stride: null
  cutoff: null        # clip every SFA output but the last to this many std (null: 4; inf: off)
  features: null      # [reduce, out] slow features per field, per level (the last repeats)
  top_grid: null      # add levels until the grid is at most this many cells per side
  top_layers: null    # flat thesis layers on top
  weights: null       # pooled (one SFA for all fields, MDP's CloneLayer), field_means, separate
