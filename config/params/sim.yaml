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
    startup_timeout: 60.0     # s to wait for the first answers
    camera_enabled: false     # publish /camera/* and move the truth to /ball/truth
    camera_config: ''         # '' = config/camera.yaml
    shutdown_when_finished: false
