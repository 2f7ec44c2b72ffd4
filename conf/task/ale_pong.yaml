# Atari Pong from the Arcade Learning Environment (needs `pip install -e ".[atari]"`).
# Every key except `name`, `time_frame` and `walk` goes to torch_sfa.envs.AlePongParams;
# null means its default. Frames: the 160x160 playfield, grayscale, resized to image_size.
defaults:
  - ale_pong_schema   # every AlePongParams field is a key
  - _self_
name: ale_pong
image_size: 40       # pixels per side (null: the full 160x160 playfield, for features=hsfa)
frame_skip: 4        # emulator frames per agent step, the frame the max of the last two
max_pool: true
sticky: 0.25         # ALE's repeat_action_probability (v5 default)
max_steps: 500       # agent steps per episode: the fitness is the score in the first 500
                     # steps (2000 frames) of a game; null: the whole game to 21 points
resize_mode: bilinear  # how the playfield becomes image_size: bilinear (antialiased) | area |
                     # max (block maxima: the ball keeps its full brightness)
vectorization: sync  # sync | async (Gymnasium vector env; async: one process per env)
time_frame: false
walk:                # the SFA phase's random walk: a uniform random action in [-1, 1]
  rate: 1.0          # (down / no-op / up in thirds) held until it is re-drawn, with
  noise: 0.0         # probability retarget_prob per step
  retarget_prob: 0.2
  aim_prob: 0.2      # torch_sfa.envs.AleAimedWalk: on 20% of the approaches the paddle
  aim_spread: 8.0    # goes where the ball will cross its face (+-8 pixels): rallies in the data
