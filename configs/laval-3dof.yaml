# The paper's robot (Barnett & Gosselin, Table 1) and limits (eq. 42).
# Robot frame: origin at the centroid of the spool attachment points, z pointing down.
robot:
  anchors_m:
    - [5.0655, -1.9978, -0.0652]
    - [-5.1958, -2.3085, -0.0096]
    - [0.1302, 4.3064, 0.0747]
  mass_kg: 1.0
limits:
  speed_mps: 2.0
  accel_mps2: 4.0
  tangential_jerk_mps3: 50.0
  tension_min_npkg: 2.0
  tension_max_npkg: 8.0
planner:
  beta_max_deg: 30.0          # pi/6
  segment_length_m: 0.001
  time_step_s: 0.001
gcode:
  bed:
    origin_m: [-0.1, -0.1, 5.0]   # bed origin so a 200 mm part sits around x = y = 0
    rotation_deg: 0.0
    flip_z: true
  smoothing:
    method: blend             # fill corners blended; boundaries are never smoothed
    tolerance_mm: 0.2
output:
  rate_hz: 1000.0
