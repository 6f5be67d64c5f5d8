# The real table's hardware: the serial link to the microcontroller and the calibration of the
# eight rods' motors. Loaded by foosball_bridge.calibration.load_hardware(); used by bridge_node.
# Procedure for measuring these numbers: docs/hardware.md. Wire protocol: docs/protocol.md.
#
# Joints are team-relative (docs/architecture.md): slide in metres, positive to the team's left
# as it faces the opponent goal, 0 with the rod centred; spin in radians, 0 with the players
# hanging down, positive with the feet towards the opponent goal. Per axis:
#     steps = zero_offset + sign * steps_per_unit * joint     (rounded to the nearest step)
# and the firmware's step count is 0 at the home switch after homing.

serial:
  port: /dev/ttyACM0     # the microcontroller's USB CDC device (a udev symlink is better, see docs)
  baud: 921600           # ignored by USB CDC; matters for a real UART (8N1, no flow control)

# Rods the computer drives: all, a team (home, away) or single rods (away_goalkeeper, ...).
# Against a human, drive only the robot's side, e.g. [away]; the other rods stay disabled.
driven: [all]

# Shared by every rod; a rod's own section below overrides any key. Limits (min, max) default to
# the table's (config/table.yaml: slide travel of each rod, spin_min/spin_max) and may only be
# narrower; speed limits default to the table's rod limits.
defaults:
  slide:
    # GT2 belt on a 20-tooth pulley (40 mm per turn), motor controller at 800 steps per turn.
    steps_per_metre: 20000.0
    max_speed: 2.0             # m/s
    max_acceleration: 40.0     # m/s^2
  spin:
    # Direct drive, 3200 steps per turn (200-step motor, 16 microsteps): 3200 / (2 pi).
    steps_per_radian: 509.2958178940651
    max_speed: 25.0            # rad/s
    max_acceleration: 1500.0   # rad/s^2
    min: -1.6                  # rad
    max: 1.6

# Per rod: motor channel of the microcontroller (0-7), direction sign and zero offset of each axis.
# All motors sit on one side of the table with positive steps towards table +y (slide) and the
# same turning sense (spin), so the away rods, whose joints point the other way, have sign -1.
# Slide zero offsets: the home switch is 5 mm beyond the travel limit at the table's y = 0 wall,
# so zero_offset = (travel + 0.005 m) * steps_per_metre (travel from config/table.yaml).
# Spin zero offsets: the index sensor sits at the hanging-down (block) position.
rods:
  home_goalkeeper:
    channel: 0
    slide: {sign: 1, zero_offset: 6650}     # travel 0.3275 m
    spin: {sign: 1, zero_offset: 0}
  home_defense:
    channel: 1
    slide: {sign: 1, zero_offset: 4250}     # travel 0.2075 m
    spin: {sign: 1, zero_offset: 0}
  home_midfield:
    channel: 2
    slide: {sign: 1, zero_offset: 1850}     # travel 0.0875 m
    spin: {sign: 1, zero_offset: 0}
  home_attack:
    channel: 3
    slide: {sign: 1, zero_offset: 2650}     # travel 0.1275 m
    spin: {sign: 1, zero_offset: 0}
  away_goalkeeper:
    channel: 4
    slide: {sign: -1, zero_offset: 6650}
    spin: {sign: -1, zero_offset: 0}
  away_defense:
    channel: 5
    slide: {sign: -1, zero_offset: 4250}
    spin: {sign: -1, zero_offset: 0}
  away_midfield:
    channel: 6
    slide: {sign: -1, zero_offset: 1850}
    spin: {sign: -1, zero_offset: 0}
  away_attack:
    channel: 7
    slide: {sign: -1, zero_offset: 2650}
    spin: {sign: -1, zero_offset: 0}
