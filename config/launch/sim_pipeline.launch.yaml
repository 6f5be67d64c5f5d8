# A match on the simulated table with the camera pipeline in the loop: sim_node renders its
# synthetic camera (the truth goes to /ball/truth), tracker_node turns the images into /ball,
# and the agents play on what the camera sees. Takes sim_match's arguments.
#
#   foosball launch sim_pipeline                                  SB vs IB, 120 s, lockstep
#   foosball launch sim_pipeline home_agent:=ea away_agent:=ib time_limit:=30 bag:=bags/ea_ib_cam
#   foosball launch sim_pipeline mode:=realtime                   120 Hz wall clock
#
# Lockstep still works with the tracker in between: the tracker stamps /ball with the image's
# stamp, which is sim_node's step stamp, so the agents' synchronised inputs (/ball from the
# tracker, /rods/state and /game/state from sim_node) agree once the tracker has answered.
# The game is no longer the in-process game of the same seed (the agents see measured balls).
# Lockstep only advances at a useful rate when no image is lost on its way to the tracker:
# the processes get the Fast DDS profile config/params/fastdds_camera.xml (a shared-memory
# segment that holds a whole 640 x 360 image; with the default one, ~2 steps/s).
# The recorder leaves the images out by default (~80 MB per game second): record_images:=true.
launch:
- arg: {name: config_dir, default: '$(env FOOSBALL_CONFIG_DIR $(find-pkg-share foosball_core)/config)',
        description: "the configuration tree the defaults below are read from: $FOOSBALL_CONFIG_DIR
          (a checkout's config/, set by scripts/env.sh), else the installed
          share/foosball_core/config"}
- arg: {name: home_agent, default: sb,
        description: 'agent of the home team (defends x = 0): sb, ib, rs, ea, rhea, ...'}
- arg: {name: away_agent, default: ib, description: 'agent of the away team'}
- arg: {name: home_config, default: '', description: "home agent's config YAML ('' = defaults)"}
- arg: {name: away_config, default: '', description: "away agent's config YAML ('' = defaults)"}
- arg: {name: seed, default: '0',
        description: 'seed of the game (kickoffs, camera noise) and of the agents'}
- arg: {name: time_limit, default: '0', description: 'game seconds; 0 = the table rule (120 s)'}
- arg: {name: goal_limit, default: '0', description: 'goals that end the game; 0 = the table rule (10)'}
- arg: {name: mode, default: lockstep, choice: [{value: lockstep}, {value: realtime}],
        description: 'clock of sim_node: lockstep (waits for both agents) or realtime (120 Hz)'}
- arg: {name: record, default: 'true', description: 'record the match into a bag'}
- arg: {name: bag, default: '', description: "bag directory; '' = rosbag2_YYYY_MM_DD-HH_MM_SS"}
- arg: {name: max_bag_size, default: '0',
        description: "bytes per bag file: the recorder starts NAME_1.mcap, ... once a file holds
          this much (rosbag2's --max-bag-size); 0 = one file"}
- arg: {name: max_bag_duration, default: '0',
        description: "seconds per bag file (rosbag2's --max-bag-duration); 0 = no limit"}
- arg: {name: record_images, default: 'false',
        description: 'also record /camera/image_raw and /camera/camera_info (large)'}
- arg: {name: sim_params, default: '$(var config_dir)/params/sim.yaml',
        description: "sim_node's parameters file"}
- arg: {name: tracker_params, default: '$(var config_dir)/params/tracker.yaml',
        description: "tracker_node's parameters file"}
- arg: {name: fastdds_profile, default: '$(var config_dir)/params/fastdds_camera.xml',
        description: "Fast DDS XML profile of every process (FASTRTPS_DEFAULT_PROFILES_FILE), one
          whose shared memory holds whole images; '' = the environment's"}
- arg: {name: start_delay, default: '1.0',
        description: 'seconds before the agents start (sim_node waits for the tracker, the agents
          and the recorder either way: wait_for)'}
- arg: {name: viewer, default: 'false',
        description: 'serve the game live to Foxglove (ws://127.0.0.1:viewer_port) and publish
          /table/markers for RViz (docs/viewing.md)'}
- arg: {name: viewer_port, default: '8765', description: "the viewer's WebSocket port"}

- set_env: {if: "$(eval \"'$(var fastdds_profile)' != ''\")", name: FASTRTPS_DEFAULT_PROFILES_FILE,
           value: $(var fastdds_profile)}

# The recorder first, so that it is subscribed before the first step is taken.
- let: {name: recorded_topics,
        value: '/ball /ball/truth /rods/state /home/rod_targets /away/rod_targets /game/state
          /clock'}
- let: {if: $(var record_images), name: recorded_topics,
        value: '$(var recorded_topics) /camera/image_raw /camera/camera_info'}
# What sim_node waits for before it publishes step 0 (wait_for, docs/nodes.md): the tracker
# between the camera and /ball, both agents, and the recorder on every recorded topic.
- let: {name: wait_for,
        value: 'tracker_node subscribes /camera/image_raw; tracker_node publishes /ball;
          home_agent subscribes /ball /rods/state /game/state;
          home_agent publishes /home/rod_targets;
          away_agent subscribes /ball /rods/state /game/state;
          away_agent publishes /away/rod_targets'}
# Each agent answers no state before its targets reach sim_node and, when recording, the
# recorder (agent_node wait_subscribers): the bag then holds every answer from step 0.
- let: {name: target_readers, value: '1'}
- let: {if: $(var record), name: target_readers, value: '2'}
- let: {if: $(var record), name: wait_for,
        value: '$(var wait_for); recorder subscribes $(var recorded_topics)'}
- node:
    if: $(var record)
    pkg: foosball_bag
    exec: recorder_node
    name: recorder
    param:
    - {name: output, value: $(var bag)}
    - {name: max_bag_size, value: $(var max_bag_size)}
    - {name: max_bag_duration, value: $(var max_bag_duration)}
    - {name: topics, value: $(var recorded_topics)}
    - name: custom_data
      value: ['launch=sim_pipeline', 'home_agent=$(var home_agent)',
              'away_agent=$(var away_agent)', 'seed=$(var seed)', 'mode=$(var mode)',
              'ball=tracker']

- node:
    pkg: foosball_sim
    exec: sim_node
    name: sim_node
    on_exit: shutdown
    param:
    - from: $(var sim_params)
    - {name: mode, value: $(var mode)}
    - {name: seed, value: $(var seed)}
    # sim_node declares time_limit a double: 3 is given to it as 3.0.
    - {name: time_limit, value: "$(eval 'float($(var time_limit))')"}
    - {name: goal_limit, value: $(var goal_limit)}
    - {name: camera_enabled, value: true}
    - {name: shutdown_when_finished, value: true}
    - {name: wait_for, value: $(var wait_for)}

# /camera/image_raw -> /ball, stamped with the image's (= the step's) stamp.
- node:
    pkg: foosball_vision
    exec: tracker_node
    name: tracker_node
    param:
    - from: $(var tracker_params)

# The agents, on the tracker's /ball: the first step is taken once both have answered.
- timer:
    period: $(var start_delay)
    children:
    - node:
        pkg: foosball_agents
        exec: agent_node
        name: home_agent
        param:
        - {name: agent, value: $(var home_agent)}
        - {name: team, value: home}
        - {name: wait_subscribers, value: $(var target_readers)}
        - {name: agent_config, value: $(var home_config)}
        - {name: seed, value: $(var seed)}
        # The node clock is sim_node's /clock: RodTargets stamps share its time base.
        - {name: use_sim_time, value: true}

    - node:
        pkg: foosball_agents
        exec: agent_node
        name: away_agent
        param:
        - {name: agent, value: $(var away_agent)}
        - {name: team, value: away}
        - {name: wait_subscribers, value: $(var target_readers)}
        - {name: agent_config, value: $(var away_config)}
        - {name: seed, value: $(var seed)}
        # The node clock is sim_node's /clock: RodTargets stamps share its time base.
        - {name: use_sim_time, value: true}

# The live view (docs/viewing.md): Foxglove over WebSocket, RViz on /table/markers.
- include:
    if: $(var viewer)
    file: $(dirname)/viewer.launch.yaml
    arg:
    - {name: port, value: $(var viewer_port)}
