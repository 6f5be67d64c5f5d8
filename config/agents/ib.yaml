# Interpolated Block (thesis 2.2.3, Algorithm 2): as Simple Block, but each rod's nearest player
# goes to where the ball's straight path (reflected off the side walls) crosses the rod; the
# spin rule and thresholds are SB's:
#   ball_x < rod_x - rottmin -> AVOID, ball_x < rod_x + rottmax -> SHOOT, else BLOCK.
# Loaded by foosball_agents.registry.load_agent_params; keys left out take the defaults of
# foosball_agents.reference.InterpolatedBlockConfig.
agent: ib
params:
  # m behind the rod axis beyond which the rod lifts its feet (AVOID): a BLOCKing foot covers
  # the axis +-10 mm, so a ball centre more than 10 + 17.5 mm behind is clear of it.
  rottmin: 0.03
  # m ahead of the rod axis within which the rod swings forward (SHOOT = 0.5 rad puts the
  # footprint 34 mm ahead, reaching 44 mm; the swing touches a ball centre up to 61.5 mm ahead).
  rottmax: 0.06
