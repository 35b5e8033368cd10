# Hangprinter v4 (four lines: A, B, C low, D on the ceiling), from the public RepRapFirmware
# config (tobbelobb/hangprinter firmware/RepRapFirmware/Duet3/config.g, GPL-2.0; a copy in
# ../shared/gcode/config.g):
#   M669 A0.0:-1610.98:-131.53 B1314.22:1268.14:-121.28 C-1415.73:707.61:-121.82
#        D-0.00:0.01:2299.83        anchors, mm, relative to the homed mover
#   M666 R75.546:75.659:76.128:75.192   spool radii incl. buildup when homed, mm
#   M666 Q0.128181                      spool buildup, mm (r^2 grows Q per mm of line wound)
#   M666 U2:2:2:4                       mechanical advantage (line ends per mover)
#   M666 O1:1:1:1                       lines per spool (spool_buildup_m = Q O = 0.128181 mm)
#   M666 S20000                         line stiffness EA, N (flex compensation)
#   M666 L20:20:20:20 H255:255:255:255  motor / spool gear teeth -> 12.75 motor turns/spool turn
#   M666 J25:25:25:25                   full steps per motor revolution
#   M666 W1.0                           mover 1 kg
#   M666 I0 X70 T10                     planned force min 0 N, max 70 N, target 10 N
#   M203 X36000 (600 mm/s), M204 P2000  print speed cap, printing acceleration
# Not modelled here: M669 S/T (segmentation). With line_stiffness_n the written lengths are
# the unstretched ones under the planned tensions, and the tension columns are always written.
# The minimum force is 2 N, not RRF's 0: a line at 0 N is slack.
#
# Frame: RRF's, z up, origin at the homed mover above the bed's centre; gravity (0, 0, -g).
# The wrench-feasible workspace at these limits (some tension in [2, 70] N holds the mover
# at rest; wrench.static_margin_npkg on a 2 cm grid), horizontal sections:
#   z = 0 (bed):  x -1.32..1.22 m, y -1.48..1.18 m (2.90 m^2), square |x|, |y| <= 0.44 m
#   z = 0.5 m:    x -0.96..0.88 m, y -1.08..0.86 m (1.68 m^2), square <= 0.34 m
#   z = 1.0 m:    x -0.64..0.60 m, y -0.72..0.58 m (0.78 m^2), square <= 0.22 m
#   z = 1.5 m:    x -0.36..0.34 m, y -0.42..0.34 m (0.27 m^2), square <= 0.12 m
#   z = 2.0 m:    0.03 m^2 around the axis under D
robot:
  frame: z_up
  anchors_m:
    - [0.0, -1.61098, -0.13153]
    - [1.31422, 1.26814, -0.12128]
    - [-1.41573, 0.70761, -0.12182]
    - [0.0, 0.00001, 2.29983]
  mass_kg: 1.0
  spool_radii_m: [0.075546, 0.075659, 0.076128, 0.075192]
  mechanical_advantage: [2.0, 2.0, 2.0, 4.0]
  spool_buildup_m: 0.000128181
  line_stiffness_n: 20000.0
  motor:
    gear_ratio: 12.75
    counts_per_rev: 25.0
limits:
  speed_mps: 0.6
  accel_mps2: 2.0
  tangential_jerk_mps3: 50.0
  tension_min_n: 2.0
  tension_max_n: 70.0
  tension_target_n: 10.0
planner:
  beta_max_deg: 30.0
  segment_length_m: 0.001
  time_step_s: 0.001
gcode:
  bed:
    origin_m: [-0.14, -0.16, 0.0]   # G-code (140, 160) mm, the sample's middle, over the origin
    rotation_deg: 0.0
    flip_z: false                   # G-code z up = robot z up
  smoothing:
    method: blend
    tolerance_mm: 0.2
output:
  rate_hz: 1000.0
