# The real table's chain (table.launch.yaml) without the table: the microcontroller emulator
# (`foosball mcu-emulator`, on a pty) replaces the microcontroller, and the simulator stands in
# for the table and its camera.
#
#   foosball launch table_dry_run                           EA (away, robot) vs IB, 120 s
#   foosball launch table_dry_run agent:=ib opponent_agent:=sb time_limit:=30 bag:=bags/dry
#   foosball launch table_dry_run port:=/tmp/my-mcu emulator_log:=/tmp/mcu.jsonl
#
# Wiring:
#   sim_node (realtime, 120 Hz, camera on) -> /camera/image_raw -> tracker_node -> /ball
#                                          -> /ball/truth, /rods/state, /game/state
#   robot agent (table.launch.yaml, sync_inputs false) -> /<robot_team>/rod_targets, read by
#        bridge_node -> SET_TARGETS frames -> the emulator's pty (`port`), and by
#        sim_node, which moves the simulated rods with the same targets
#   opponent agent (this file) -> /<other team>/rod_targets -> sim_node (bridge_node ignores
#        them: the other team's rods are not driven)
# Both agents play on what the camera sees and read the simulated rods on /rods/state;
# bridge_node's rod state (the emulator's measured positions) goes to /bridge/rods/state.
#
# The launch ends with the game (sim_node: on_exit shutdown) or at Ctrl-C, exit code 0.
launch:
- arg: {name: config_dir, default: '$(env FOOSBALL_CONFIG_DIR $(find-pkg-share foosball_core)/config)',
        description: "the configuration tree the defaults below are read from: $FOOSBALL_CONFIG_DIR
          (a checkout's config/, set by scripts/env.sh), else the installed
          share/foosball_core/config"}
- arg: {name: robot_team, default: away, choice: [{value: home}, {value: away}],
        description: 'the side bridge_node drives and the robot agent plays'}
- arg: {name: agent, default: ea, description: "the robot's agent: sb, ib, rs, ea, rhea, ..."}
- arg: {name: agent_config, default: '', description: "robot agent's config YAML ('' = defaults)"}
- arg: {name: opponent_agent, default: ib,
        description: 'agent of the other side, playing on the simulator only'}
- arg: {name: opponent_config, default: '',
        description: "opponent agent's config YAML ('' = defaults)"}
- arg: {name: seed, default: '0', description: 'seed of the game (kickoffs, camera noise) and of the agents'}
- arg: {name: time_limit, default: '0', description: 'game seconds; 0 = the table rule (120 s)'}
- arg: {name: goal_limit, default: '0', description: 'goals that end the game; 0 = the table rule (10)'}
- arg: {name: port, default: /tmp/foosball-mcu-dry-run,
        description: "symlink to the emulator's pty, bridge_node's port (one per running dry run)"}
- arg: {name: emulator_options, default: '--positions --homing-time 0.5',
        description: 'options of `foosball mcu-emulator` (--positions: report measured positions;
          --drop P, --corrupt P, --mute-after S, ...: faults)'}
- arg: {name: emulator_log, default: '',
        description: "JSON-lines log of every command the emulator receives ('' = none)"}
- arg: {name: emulator_linger, default: '1.5',
        description: "seconds the emulator outlives a Ctrl-C (to answer the bridge's emergency stop)"}
- arg: {name: record, default: 'true', description: 'record the game into a bag'}
- arg: {name: bag, default: '', description: "bag directory; '' = rosbag2_YYYY_MM_DD-HH_MM_SS"}
- arg: {name: sim_params, default: '$(var config_dir)/params/sim.yaml',
        description: "sim_node's parameters file"}
- arg: {name: start_delay, default: '2.0',
        description: 'seconds before sim_node starts the game, so that the emulator, the bridge,
          the tracker, the agents and the recorder are up at the kickoff'}
- arg: {name: fastdds_profile, default: '$(var config_dir)/params/fastdds_camera.xml',
        description: "Fast DDS XML profile of every process (FASTRTPS_DEFAULT_PROFILES_FILE), one
          whose shared memory holds whole images; '' = the environment's"}

- let: {name: other_team, value: "$(eval \"'home' if '$(var robot_team)' == 'away' else 'away'\")"}
- let: {name: emulator_log_option,
        value: "$(eval \"'--log ' + '$(var emulator_log)' if '$(var emulator_log)' else ''\")"}
- set_env: {if: "$(eval \"'$(var fastdds_profile)' != ''\")", name: FASTRTPS_DEFAULT_PROFILES_FILE,
           value: $(var fastdds_profile)}

# The microcontroller: a pty at `port`, speaking docs/protocol.md. At Ctrl-C every process
# gets SIGINT at once; like the real microcontroller, the emulator stays up for
# `emulator_linger` seconds more, so that it still acknowledges bridge_node's emergency stop.
# The script is one quoted piece without substitutions: ros2 launch splits the text between
# substitutions with shlex on its own, and passes each substitution's value as one argument.
# So the script takes the linger as $1 and splits the rest ($@ unquoted): the emulator options
# arrive as one argument, the log option as one (or an empty one).
- executable:
    name: mcu_emulator
    cmd: >-
      sh -c 'linger=$1; shift; "$0" mcu-emulator $@ & pid=$!;
      trap "sleep $linger; kill -INT $pid" INT TERM; wait $pid; wait $pid'
      $(find-pkg-prefix foosball_bringup)/lib/foosball_bringup/foosball $(var emulator_linger)
      --link $(var port) $(var emulator_options) $(var emulator_log_option)

# The real table's processes: tracker, bridge, the robot's agent, the recorder. No camera_node
# (sim_node renders the images), the synthetic camera's calibration.
- include:
    file: $(dirname)/table.launch.yaml
    arg:
    - {name: camera, value: 'false'}
    - {name: calibration, value: ''}
    - {name: port, value: $(var port)}
    - {name: driven, value: '[$(var robot_team)]'}
    - {name: bridge_rods_topic, value: /bridge/rods/state}
    - {name: opponent, value: $(var opponent_agent)}
    - {name: launch_name, value: table_dry_run}
    - {name: agent_sim_time, value: 'true'}  # sim_node is the clock

# The other side, on the simulator.
- node:
    pkg: foosball_agents
    exec: agent_node
    name: $(var other_team)_agent
    param:
    - {name: agent, value: $(var opponent_agent)}
    - {name: team, value: $(var other_team)}
    - {name: agent_config, value: $(var opponent_config)}
    - {name: seed, value: $(var seed)}
    - {name: use_sim_time, value: true}  # sim_node's /clock, as the robot's agent

# The table and its camera, in real time; the game starts once the others are up: sim_node's
# clock starts once the tracker, both agents, the bridge and the recorder are on the graph
# (wait_for, docs/nodes.md).
- let: {name: wait_for,
        value: 'tracker_node subscribes /camera/image_raw; tracker_node publishes /ball;
          $(var robot_team)_agent subscribes /ball /rods/state /game/state;
          $(var robot_team)_agent publishes /$(var robot_team)/rod_targets;
          $(var other_team)_agent subscribes /ball /rods/state /game/state;
          $(var other_team)_agent publishes /$(var other_team)/rod_targets;
          bridge_node subscribes /$(var robot_team)/rod_targets'}
- let: {if: $(var record), name: wait_for,
        value: '$(var wait_for); recorder subscribes /ball /ball/truth /rods/state
          /home/rod_targets /away/rod_targets /game/state /clock'}
- timer:
    period: $(var start_delay)
    children:
    - node:
        pkg: foosball_sim
        exec: sim_node
        name: sim_node
        on_exit: shutdown
        param:
        - from: $(var sim_params)
        - {name: mode, value: realtime}
        - {name: seed, value: $(var seed)}
        - {name: time_limit, value: "$(eval 'float($(var time_limit))')"}
        - {name: goal_limit, value: $(var goal_limit)}
        - {name: camera_enabled, value: true}
        - {name: shutdown_when_finished, value: true}
        - {name: wait_for, value: $(var wait_for)}
