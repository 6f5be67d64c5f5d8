# Parameters of sim_node (ROS 2 params file: `--ros-args --params-file config/params/sim.yaml`).
/**:
  ros__parameters:
    table_config: ''          # '' = config/table.yaml
    seed: 0                   # kickoff directions (and camera noise)
    mode: lockstep            # lockstep | realtime
    time_limit: 0.0           # seconds; 0 = the table's rule (120)
    goal_limit: 0             # 0 = the table's rule (10)
    active_teams: [home, away]  # teams lockstep waits for
    lockstep_timeout: 1.0     # s a team may take to answer before the game steps without it
    startup_timeout: 60.0     # s to wait for the wait_for participants, then for the first answers
    # wait_for: 'home_agent subscribes /ball; home_agent publishes /home/rod_targets; ...'
    #                         # unset = start at once; the launch files set it (docs/nodes.md)
    real_time_factor: 1.0     # realtime: game seconds per wall second (the loop's rate x 120 Hz)
    diagnostics_period: 1.0   # s between /diagnostics messages (loop rate, overruns, dropped targets)
    camera_enabled: false     # publish /camera/* and move the truth to /ball/truth
    camera_config: ''         # '' = config/camera.yaml
    shutdown_when_finished: false
