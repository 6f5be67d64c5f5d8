# The table's hardware as the Arduino Mega 2560 firmware drives it (firmware/README.md): the
# same as config/hardware.yaml but with the slide motor controllers at 400 steps per turn
# (half of 800): the Mega sustains 25 200 steps/s per axis with all 16 axes moving, the
# slides' 2 m/s need 20 000 steps/s here (40 000 at 800 steps per turn).
# Run bridge_node with hardware_config:=firmware/config/hardware.yaml against this firmware;
# `make -C firmware` builds from it (HARDWARE=...); config/hardware.yaml itself is refused.
# Procedure for measuring these numbers: docs/hardware.md. Wire protocol: docs/protocol.md.
#
# Joints are team-relative (docs/architecture.md): slide in metres, positive to the team's left
# as it faces the opponent goal, 0 with the rod centred; spin in radians, 0 with the players
# hanging down, positive with the feet towards the opponent goal. Per axis:
#     steps = zero_offset + sign * steps_per_unit * joint     (rounded to the nearest step)
# and the firmware's step count is 0 at the home switch after homing.

serial:
  port: /dev/ttyACM0     # the microcontroller's USB CDC device (a udev symlink is better, see docs)
  baud: 1000000          # the Mega's USB serial (ATmega16U2) at 1 Mbaud, U2X (UBRR 1)

# Rods the computer drives: all, a team (home, away) or single rods (away_goalkeeper, ...).
# Against a human, drive only the robot's side, e.g. [away]; the other rods stay disabled.
driven: [all]

# Shared by every rod; a rod's own section below overrides any key. Limits (min, max) default to
# the table's (config/table.yaml: slide travel of each rod, spin_min/spin_max) and may only be
# narrower; speed limits default to the table's rod limits.
defaults:
  slide:
    # GT2 belt on a 20-tooth pulley (40 mm per turn), motor controller at 400 steps per turn.
    steps_per_metre: 10000.0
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
    slide: {sign: 1, zero_offset: 3325}     # travel 0.3275 m
    spin: {sign: 1, zero_offset: 0}
  home_defense:
    channel: 1
    slide: {sign: 1, zero_offset: 2125}     # travel 0.2075 m
    spin: {sign: 1, zero_offset: 0}
  home_midfield:
    channel: 2
    slide: {sign: 1, zero_offset: 925}     # travel 0.0875 m
    spin: {sign: 1, zero_offset: 0}
  home_attack:
    channel: 3
    slide: {sign: 1, zero_offset: 1325}     # travel 0.1275 m
    spin: {sign: 1, zero_offset: 0}
  away_goalkeeper:
    channel: 4
    slide: {sign: -1, zero_offset: 3325}
    spin: {sign: -1, zero_offset: 0}
  away_defense:
    channel: 5
    slide: {sign: -1, zero_offset: 2125}
    spin: {sign: -1, zero_offset: 0}
  away_midfield:
    channel: 6
    slide: {sign: -1, zero_offset: 925}
    spin: {sign: -1, zero_offset: 0}
  away_attack:
    channel: 7
    slide: {sign: -1, zero_offset: 1325}
    spin: {sign: -1, zero_offset: 0}
