# The foosball table: geometry, rods, limits, physics and game rules.
# SI units (metres, seconds, radians, kilograms). Frame `table`: origin at the home goal-end
# corner, x towards the away goal, y across. Loaded by foosball_core.table.load_table(); every
# other module takes its numbers from there.
#
# Sources: the thesis (section 2.2.2, Figure 2.2, eq. 3.2) and ../shared/design.md for the
# layout; measurements of retail tables (ITSF rules, common Garlando/Leonhart-style tables)
# where the thesis is silent. Each value notes where it comes from.

field:
  length: 1.2          # playing field along x (thesis Figure 2.2, design brief)
  width: 0.68          # playing field across y (thesis Figure 2.2, design brief)
  goal_width: 0.20     # goal mouth, centred on y = width / 2 (retail tables: 200-205 mm)
  goal_depth: 0.08     # pocket behind the goal line that swallows a scored ball
  wall_restitution: 0.7  # ball-wall bounce (hardwood/ABS boards return ~0.6-0.75)

ball:
  diameter: 0.035      # ITSF regulation ball: 34-36 mm
  mass: 0.024          # regulation ball: 22-25 g
  # Linear damping: fraction of its speed the ball keeps per second (cloth and air).
  damping_per_second: 0.75
  # Constant rolling-resistance deceleration, m/s^2 (a ball rolled at 1 m/s stops in ~2.5 m).
  rolling_deceleration: 0.2

# Slanted areas of the playfield (thesis Figure 2.2, hatched): the ball feels a constant
# acceleration away from the long edges and out of the corners. A ~3 degree slope gives a
# rolling ball (5/7) g sin(3 deg) ~ 0.37 m/s^2.
slopes:
  edge_width: 0.03     # band along each long wall (y near 0 and width)
  edge_acceleration: 0.4
  corner_size: 0.08    # square zone in each of the four corners
  corner_acceleration: 0.6

# Players hang from their rods; the simulation cuts them at ball-centre height (thesis 2.2.2).
player:
  width: 0.025         # foot width along the rod (y)
  thickness: 0.02      # foot thickness along the table (x) where it meets the ball plane
  axis_height: 0.08    # rod axis above the playfield
  reach: 0.075         # rod axis to toe; the toe clears the playfield by 5 mm
  restitution: 0.6     # ball-player bounce (moulded plastic feet)

# Rods per team in rod order. x positions: 75 mm + 150 mm * k (design brief); home uses
# k = home_slot, away uses k = away_slot. Spacing is the distance between neighbouring players.
# Travel (slide range) is derived: the outer players stop one half foot short of the walls.
rods:
  - name: goalkeeper
    players: 1
    spacing: 0.0
    home_slot: 0
    away_slot: 7
  - name: defense
    players: 2
    spacing: 0.24      # retail 2-man rods: 230-250 mm
    home_slot: 1
    away_slot: 6
  - name: midfield
    players: 5
    spacing: 0.12      # retail 5-man rods: 118-122 mm
    home_slot: 3
    away_slot: 4
  - name: attack
    players: 3
    spacing: 0.20      # retail 3-man rods: 180-210 mm
    home_slot: 5
    away_slot: 2
rod_x_first: 0.075
rod_x_pitch: 0.15

# Motor limits of the automated table's rods, followed by the rod controller (thesis: PID).
# A strong DC motor on a belt drive: ~2 m/s slide; spin 25 rad/s (a hard amateur shot).
limits:
  slide_speed: 2.0           # m/s
  slide_acceleration: 40.0   # m/s^2
  spin_speed: 25.0           # rad/s
  spin_acceleration: 1500.0  # rad/s^2
  spin_min: -1.6             # feet all the way back and up
  spin_max: 1.6              # feet all the way forward and up

# Spin presets shared by SB, IB, EA and RHEA. With the numbers above the feet touch the ball
# plane for |spin| < acos((axis_height - ball radius) / reach) = 0.59 rad.
spin_presets:
  avoid: -1.5707963267948966  # feet swung back and up: the ball passes under
  block: 0.0                  # hanging straight down
  shoot: 0.5                  # swung forward 29 degrees, still touching the ball plane

physics:
  rate: 120                 # steps per second (thesis; the camera's frame rate)
  # Substeps are added when the ball or a foot moves faster than this per substep, so the
  # ball never tunnels through a foot or a wall.
  max_travel_per_substep: 0.012
  max_substeps: 8
  solver_iterations: 10

rules:
  time_limit: 120.0         # seconds (thesis chapter 5)
  goal_limit: 10
  kickoff_speed: 1.0        # m/s, the push in a random direction at kickoff (thesis 2.2.2)
  # Stall reset (thesis 2.2.2: the ball "stopped moving dynamically"): when the ball stays
  # inside a box this long (x) and this wide (y) for stall_time. That catches a ball at rest or
  # pinned, and also two opposing rods (150 mm apart) kicking it back and forth along one line
  # for ever, which a radius rule misses: such a rally repeats every ~8 steps at ~3 m/s.
  stall_time: 3.0           # s
  stall_length: 0.2         # m along the table
  stall_width: 0.02         # m across
