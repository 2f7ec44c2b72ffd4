# The learning system of the thesis (section 3.2, figure 3.1): SFA phase, analysis, RL phase.
# `python train.py task=pong` runs it with the defaults below; every key can be overridden on
# the command line (`rl.runs=20`), and `-m` sweeps comma-separated values.
defaults:
  - config_schema    # the typed schema (torch_sfa/experiment/schema.py)
  - task: pong
  - features: sfa
  - optimizer: fem
  - _self_
  # Presets and sweeps come last so they can override everything above.
  - experiment: null
  - sweep: null

seed: 0              # seeds data collection, noise layers, environments and the optimizer
device: auto         # auto (CUDA when present) | cpu | cuda | cuda:N
resume: false        # false | true (latest matching checkpoint under paths.outputs) | path
threads: auto        # torch CPU threads: auto = cores / parallel jobs (joblib launcher), or an int
step_threads: 1      # at most this many while stepping environments (collection, RL rollouts):
                     # their tensors are small and extra threads cost more than they give
                     # (docs/results.md); null = `threads`

# SFA phase: random-walk frames from a batch of environments.
collect:
  frames: 96000      # total frames over all environments (each env runs frames / envs steps);
                     # fewer overfit the quadratic layers (docs/results.md, table 4.1)
  envs: 64           # independent sequences; time derivatives never cross them
  stream: auto       # auto | true | false: stream the walk instead of holding it (auto: when
                     # the training + analysis frames in float32 exceed 2 GiB, e.g. 200x200).
                     # Every pass (one per fitted layer, two for the analysis) re-runs the walk
                     # from its seeds: envs in groups, each group's walk in time blocks
  chunk_mb: 160      # MiB of frames per streamed chunk (~1000 frames at 200x200; the stack
                     # widens a chunk ~6x inside); a time difference across blocks of S steps
                     # is lost (1/S of them; blocks of >= 256 steps come first)

# Correlation analysis: fresh random-walk data (64 x 500 frames, as in docs/results.md).
analysis:
  frames: 32000

# RL phase: rl.runs independent searches, rl.episodes episodes each.  One generation is one
# batched rollout of rl.runs x rl.popsize x rl.episodes_per_sample environments.
rl:
  runs: 10
  episodes: 500
  popsize: 10              # parameter vectors sampled per search per generation
  episodes_per_sample: 1   # episodes each sampled vector plays (side by side, different starts);
                           # its fitness is their mean.  rl.episodes counts every episode and
                           # must be a multiple of popsize x episodes_per_sample
  common_starts: false     # the samples of a search in one generation play from the same
                           # episodes_per_sample starts (common random numbers)
  bias: true               # LinearPolicy bias term
  max_steps: null          # rollout step cap; null = the task's max_steps
  checkpoint_every: 5      # generations between checkpoints (also at the end, on Ctrl-C and SIGTERM)
  stop_after_episodes: null  # simulate an interruption: checkpoint and stop after this many

# Online features (issue 16): before each RL generation, `frames` frames of the SFA-phase walk
# in the world the agent faces now (after a task.drift too).  The policy features are measured
# on them (TensorBoard online/corr/*, metrics.json online_corr), then the stack's OnlineSFA
# layers learn from them (features=sfa_online); a frozen stack is only measured.
online:
  frames: 0                # walk frames per generation; 0 = off
  envs: 64                 # environments of that walk
  schedule: swap           # swap: the OnlineSFA layers take turns bottom-up, one solve_every
                           # block each, and the new stack is served whole after the top's
                           # turn | sweep: each turn served at once | cascade: all at once

logging:
  frames: 16               # environment frames written to TensorBoard as images
  progress: true           # tqdm progress bars on the terminal
  figures: true            # PNG figures (needs matplotlib)

paths:
  outputs: outputs         # root of every run and sweep directory (relative to the launch dir)
  output_dir: null         # null = Hydra's runtime output dir (set only when calling run() directly)

hydra:
  run:
    dir: ${paths.outputs}/runs/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: ${paths.outputs}/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        kv_sep: "="
        item_sep: ","
        exclude_keys: [resume, device, threads, paths.outputs, paths.output_dir,
                       rl.stop_after_episodes, logging.progress, logging.figures, sweep, experiment]
