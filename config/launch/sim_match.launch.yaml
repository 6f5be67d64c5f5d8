# A match on the simulated table: sim_node, one agent_node per team, and the recorder.
#
#   foosball launch sim_match                                  SB vs IB, 120 s, lockstep
#   foosball launch sim_match home_agent:=ea away_agent:=ib time_limit:=30 bag:=bags/ea_ib
#   foosball launch sim_match --show-args
#
# sim_node is the launch's end (on_exit: shutdown): with shutdown_when_finished it exits 0 once
# the game is over, and the launch then stops the agents and closes the bag, exiting 0.
# Lockstep is deterministic: the same seed and agents replay the in-process game exactly.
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
- arg: {name: seed, default: '0', description: 'seed of the game (kickoffs) and of the agents'}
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
- arg: {name: sim_params, default: '$(var config_dir)/params/sim.yaml',
        description: "sim_node's parameters file"}
- arg: {name: start_delay, default: '1.0',
        description: 'seconds before the agents start (sim_node waits for the agents and the
          recorder either way: wait_for)'}
- arg: {name: viewer, default: 'false',
        description: 'serve the game live to Foxglove (ws://127.0.0.1:viewer_port) and publish
          /table/markers for RViz (docs/viewing.md)'}
- arg: {name: viewer_port, default: '8765', description: "the viewer's WebSocket port"}

# What sim_node waits for before it publishes step 0 (wait_for, docs/nodes.md): both agents
# subscribed to their input (/table/state: a step in one message) and publishing their targets, and the recorder subscribed to every
# topic of the game, so that the bag has every step from step 0.
- let: {name: wait_for, value: 'home_agent subscribes /table/state;
          home_agent publishes /home/rod_targets;
          away_agent subscribes /table/state;
          away_agent publishes /away/rod_targets'}
# Each agent answers no state before its targets reach sim_node and, when recording, the
# recorder (agent_node wait_subscribers): the bag then holds every answer from step 0.
- let: {name: target_readers, value: '1'}
- let: {if: $(var record), name: target_readers, value: '2'}
- let: {if: $(var record), name: wait_for,
        value: '$(var wait_for); recorder subscribes /ball /rods/state /game/state /clock
          /home/rod_targets /away/rod_targets'}

# The recorder first, so that it is subscribed before the first step is taken.
- node:
    if: $(var record)
    pkg: foosball_bag
    exec: recorder_node
    name: recorder
    param:
    - {name: output, value: $(var bag)}
    - {name: max_bag_size, value: $(var max_bag_size)}
    - {name: max_bag_duration, value: $(var max_bag_duration)}
    - name: custom_data
      value: ['launch=sim_match', 'home_agent=$(var home_agent)', 'away_agent=$(var away_agent)',
              'seed=$(var seed)', 'mode=$(var mode)']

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
    - {name: shutdown_when_finished, value: true}
    - {name: wait_for, value: $(var wait_for)}

# The agents: the first step is taken once both have answered.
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
        # A step in one message; in lockstep the answer carries its state's simulated time.
        - {name: table_state, value: true}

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
        # A step in one message; in lockstep the answer carries its state's simulated time.
        - {name: table_state, value: true}

# The live view (docs/viewing.md): Foxglove over WebSocket, RViz on /table/markers.
- include:
    if: $(var viewer)
    file: $(dirname)/viewer.launch.yaml
    arg:
    - {name: port, value: $(var viewer_port)}
