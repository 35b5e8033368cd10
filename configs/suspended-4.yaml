# A four-cable suspended printer in the style of a camera cable-cam: four spools on posts
# at the corners of a 3 m x 3 m square, 2 m above the bed; the mover (1.5 kg) hangs from
# all four, gravity is the only force pulling it down.
#
# Frame: the paper's, z down, origin at the centroid of the four anchors.
# Workspace (some tension in [1.5, 60] N holds the mover at rest; wrench.static_margin_npkg
# on a 2 cm grid), horizontal sections, square |x|, |y| <= r:
#   z = 2.0 m (bed) r = 1.16 m;  z = 1.5 m r = 1.22 m;  z = 1.0 m r = 1.30 m;
#   z = 0.5 m r = 1.40 m;  z = 0.2 m r = 1.46 m;  z = 0.1 m: the centre is outside (the
#   lines are nearly horizontal, holding the weight needs more than 60 N).
# Nothing pulls the mover down but gravity: the downward acceleration is limited by the
# minimum tension, and no pretension can be added (the null space only trades tension
# between the two diagonal pairs of cables).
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
  tension_target_n: 6.0       # the distribution's aim; the mover's weight sets the sum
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
