# One-player Pong (thesis section 3.4.2).  Every key except `name` and `walk` goes to
# torch_sfa.envs.Pong; null means the environment's default.
defaults:
  - pong_schema   # every PongParams field is a key (null: its default)
  - _self_
name: pong
image_size: 10       # pixels per side: 5, 10, 20 or 50 in the thesis
paddle_speed: 15.0   # percent of the height per step: 15 = Pong_easy, 5 = Pong_hard
ball_speed: null
paddle_length: null
ball_radius: null
max_steps: null      # step limit per episode (an episode also ends on a miss or 10 bounces)
time_frame: false    # true: each observation also holds the previous frame (figures 4.5-4.7)
walk:                # the SFA phase's random walk (torch_sfa.envs.RandomWalk settings):
  rate: 1.0          # the paddle runs at a random constant speed, re-drawn with
  noise: 0.0         # probability 0.2 per step: slow ball and paddle features separate
  retarget_prob: 0.2 # cleanly at every image size (docs/results.md, table 4.1)
  aim_prob: 0.2      # torch_sfa.envs.AimedWalk: on 20% of the approaches the paddle goes to
  aim_spread: 10.0   # the ball (+-10 units), so rallies fill the right half of the court
drift:               # the world changes in the RL phase (docs/results.md, "Online SFA"): from
  at_episode: null   # this RL episode on, every field set here replaces the one above, e.g.
                     # task.drift.at_episode=300 task.drift.camera_x=1 (camera_x / camera_y:
                     # the picture moved by whole pixels; court_brightness: a grey court)
