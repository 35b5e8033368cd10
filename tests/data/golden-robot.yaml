# Robot config of the golden-file tests (tests/test_golden.py, scripts/regen_golden.py):
# configs/laval-3dof.yaml (the paper's robot, Barnett & Gosselin, Table 1, and limits, eq. 42)
# with the bed placed so that a 235 mm x 235 mm bed is centred on x = y = 0.
# Changing anything here changes the golden files: run `python scripts/regen_golden.py`.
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
    # flip_z maps G-code (x, y, z) mm to robot (x0 + x, y0 - y, z0 - z) / 1000 m, so the
    # bed's 0..235 mm lands on x in [-0.12, 0.115] m, y in [-0.115, 0.12] m, at z = 5.0 m
    origin_m: [-0.12, 0.12, 5.0]
    rotation_deg: 0.0
    flip_z: true
output:
  rate_hz: 1000.0
