# The thesis SFA stack applied to the driving force instead of images (figure 4.10).
defaults:
  - sfa
  - _self_
name: sfa_driving_force
source: driving_force
