# Cart-pole balancing (thesis section 3.4.1).  Every key except `name` and `walk` goes to
# torch_sfa.envs.CartPole; null means the environment's default.
defaults:
  - cartpole_schema   # every CartPoleParams field is a key (null: its default)
  - _self_
name: cartpole
width: 50            # image width in pixels (30x6, 40x8, 50x10, 100x20 in the thesis)
height: 10           # image height in pixels
max_steps: 1000      # step limit per episode
time_frame: false    # true: each observation also holds the previous frame
walk:                # the SFA phase's random walk (torch_sfa.envs.RandomWalk settings; null:
  rate: null         # its defaults 0.3 / 0.3 / 0.05, an Ornstein-Uhlenbeck force that visits
  noise: null        # many angles before the pole falls)
  retarget_prob: null
  aim_prob: null     # torch_sfa.envs.BalancingWalk: the share of episodes in which a fixed
  aim_spread: null   # controller holds the pole, pushed by the walk's action x aim_spread (1.0)
