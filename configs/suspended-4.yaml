# A four-cable suspended printer in the style of a camera cable-cam: four spools on posts
# at the corners of a 3 m x 3 m square, 2 m above the bed; the mover (1.5 kg) hangs from
# all four, gravity is the only force pulling it down.
#
# Frame: the paper's, z down, origin at the centroid of the four anchors.
# Workspace: a tension in [1.5, 60] N holds the mover at rest (wrench.static_margin_npkg,
# 2 cm grid): at the bed (z = 2.0 m) |x|, |y| < about 1.2 m; at z = 1.0 m about 1.0 m;
# close under the anchors' plane (z < 0.2 m) the lines are nearly horizontal and the
# tensions needed exceed the maximum. Because nothing pulls down but gravity, the
# downward acceleration is limited by the minimum tension, and pretension cannot be
# added (the null space only trades tension between opposite cable pairs).
robot:
  anchors_m:
    - [1.5, 1.5, 0.0]
    - [-1.5, 1.5, 0.0]
    - [-1.5, -1.5, 0.0]
    - [1.5, -1.5, 0.0]
  mass_kg: 1.5
  spool_radius_m: 0.02
limits:
  speed_mps: 0.5
  accel_mps2: 3.0
  tangential_jerk_mps3: 50.0
  tension_min_n: 1.5
  tension_max_n: 60.0
planner:
  beta_max_deg: 30.0
  segment_length_m: 0.001
  time_step_s: 0.001
gcode:
  bed:
    origin_m: [-0.14, -0.16, 2.0]   # G-code (140, 160) mm under the anchors' centre, 2 m down
    rotation_deg: 0.0
    flip_z: true
  smoothing:
    method: blend
    tolerance_mm: 0.2
output:
  rate_hz: 1000.0
