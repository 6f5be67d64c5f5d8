# The real table: the overhead camera (camera_node) and tracker_node give /ball, bridge_node
# drives the microcontroller with the targets of ONE agent_node, the robot's side; the other
# side is played by a human.
#
#   foosball launch table                                   EA plays away, /dev/video0, /dev/ttyACM0
#   foosball launch table agent:=ib robot_team:=home bag:=bags/table_run
#   foosball launch table port:=/dev/foosball-mcu device:=/dev/v4l/by-id/usb-...-video-index0
#   foosball launch --print table                           the command lines, nothing started
#
# Before the first run: calibrate the camera (`foosball calibrate`, docs/vision.md; it writes
# config/real_camera_calibration.yaml, the `calibration` default) and the rods (docs/hardware.md).
# There is no /game/state on the real table: the agent acts on every new /ball with the latest
# /rods/state (sync_inputs false). The launch runs until Ctrl-C, which stops every process;
# bridge_node sends the microcontroller an emergency stop before it exits.
#
# table_dry_run.launch.yaml includes this file with camera:=false (the simulator's camera
# stands in), the emulator's pty as `port` and bridge_rods_topic:=/bridge/rods/state.
launch:
# The camera
- arg: {name: config_dir, default: '$(env FOOSBALL_CONFIG_DIR $(find-pkg-share foosball_core)/config)',
        description: "the configuration tree the defaults below are read from: $FOOSBALL_CONFIG_DIR
          (a checkout's config/, set by scripts/env.sh), else the installed
          share/foosball_core/config"}
- arg: {name: camera, default: 'true',
        description: 'start camera_node; false: something else publishes /camera/image_raw
          (sim_node in the dry run)'}
- arg: {name: device, default: /dev/video0,
        description: 'V4L2 device of the overhead camera (path or index)'}
- arg: {name: video_file, default: '',
        description: "recorded footage to play instead of the device ('' = the device)"}
- arg: {name: camera_params, default: '$(var config_dir)/params/camera.yaml',
        description: "camera_node's parameters file (size, rate, pixel format)"}
- arg: {name: calibration, default: '$(var config_dir)/real_camera_calibration.yaml',
        description: "tracker_node's camera calibration (`foosball calibrate` writes the default;
          '' = the synthetic camera's)"}
- arg: {name: tracker_params, default: '$(var config_dir)/params/tracker.yaml',
        description: "tracker_node's parameters file"}
# The bridge
- arg: {name: port, default: /dev/ttyACM0,
        description: "serial device of the microcontroller ('' = hardware config's serial.port)"}
- arg: {name: hardware_config, default: '$(var config_dir)/hardware.yaml',
        description: 'calibration of the rod motors and the serial link (docs/hardware.md)'}
- arg: {name: bridge_params, default: '$(var config_dir)/params/bridge.yaml',
        description: "bridge_node's parameters file (rates, timeouts)"}
- arg: {name: bridge_rods_topic, default: /rods/state,
        description: "where bridge_node publishes its rod state (the agent reads /rods/state)"}
# The robot's agent
- arg: {name: robot_team, default: away, choice: [{value: home}, {value: away}],
        description: 'the side the motors drive and the agent plays'}
- arg: {name: driven, default: '[$(var robot_team)]',
        description: "rods bridge_node drives (YAML list: [away], [all], [away_attack, ...])"}
- arg: {name: agent, default: ea, description: "the robot's agent: sb, ib, rs, ea, rhea, ..."}
- arg: {name: agent_config, default: '', description: "agent's config YAML ('' = defaults)"}
- arg: {name: seed, default: '0', description: "seed of the agent"}
- arg: {name: agent_sim_time, default: 'false',
        description: "the agent's use_sim_time: true where a simulator publishes /clock (the dry
          run), so that its RodTargets stamps share the simulator's time base"}
- arg: {name: opponent, default: human,
        description: "who plays the other side (only written into the bag's metadata)"}
# Recording and middleware
- arg: {name: record, default: 'true', description: 'record the session into a bag'}
- arg: {name: bag, default: '', description: "bag directory; '' = rosbag2_YYYY_MM_DD-HH_MM_SS"}
- arg: {name: max_bag_size, default: '0',
        description: "bytes per bag file: the recorder starts NAME_1.mcap, ... once a file holds
          this much (rosbag2's --max-bag-size); 0 = one file"}
- arg: {name: max_bag_duration, default: '0',
        description: "seconds per bag file (rosbag2's --max-bag-duration); 0 = no limit"}
- arg: {name: record_images, default: 'false',
        description: 'also record /camera/image_raw and /camera/camera_info (~80 MB/s)'}
- arg: {name: launch_name, default: table, description: "the bag's `launch` metadata"}
- arg: {name: fastdds_profile, default: '$(var config_dir)/params/fastdds_camera.xml',
        description: "Fast DDS XML profile of every process (FASTRTPS_DEFAULT_PROFILES_FILE), one
          whose shared memory holds whole images; '' = the environment's"}
- arg: {name: viewer, default: 'false',
        description: 'serve the game live to Foxglove (ws://127.0.0.1:viewer_port) and publish
          /table/markers for RViz (docs/viewing.md)'}
- arg: {name: viewer_port, default: '8765', description: "the viewer's WebSocket port"}

- let: {name: other_team, value: "$(eval \"'home' if '$(var robot_team)' == 'away' else 'away'\")"}
- set_env: {if: "$(eval \"'$(var fastdds_profile)' != ''\")", name: FASTRTPS_DEFAULT_PROFILES_FILE,
           value: $(var fastdds_profile)}

- let: {name: recorded_topics,
        value: '/ball /ball/truth /rods/state /home/rod_targets /away/rod_targets /game/state
          /clock'}
- let: {if: $(var record_images), name: recorded_topics,
        value: '$(var recorded_topics) /camera/image_raw /camera/camera_info'}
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
      value: ['launch=$(var launch_name)', 'robot_team=$(var robot_team)',
              '$(var robot_team)_agent=$(var agent)', '$(var other_team)_agent=$(var opponent)',
              'seed=$(var seed)', 'ball=tracker']

# Overhead camera -> /camera/image_raw -> tracker -> /ball (stamped with the capture time).
- node:
    if: $(var camera)
    pkg: foosball_vision
    exec: camera_node
    name: camera_node
    param:
    - from: $(var camera_params)
    - {name: device, value: "'$(var device)'"}  # a string even for an index such as 0
    - {name: video_file, value: $(var video_file)}

- node:
    pkg: foosball_vision
    exec: tracker_node
    name: tracker_node
    param:
    - from: $(var tracker_params)
    - {name: calibration_file, value: $(var calibration)}

# The robot's targets -> the microcontroller; /rods/state is the commanded estimate (or the
# firmware's measured positions).
- node:
    pkg: foosball_bridge
    exec: bridge_node
    name: bridge_node
    param:
    - from: $(var bridge_params)
    - {name: hardware_config, value: $(var hardware_config)}
    - {name: port, value: $(var port)}
    - {name: driven, value: $(var driven)}
    remap:
    - {from: /rods/state, to: $(var bridge_rods_topic)}

- node:
    pkg: foosball_agents
    exec: agent_node
    name: $(var robot_team)_agent
    param:
    - {name: agent, value: $(var agent)}
    - {name: team, value: $(var robot_team)}
    - {name: agent_config, value: $(var agent_config)}
    - {name: seed, value: $(var seed)}
    - {name: sync_inputs, value: false}
    - {name: use_sim_time, value: $(var agent_sim_time)}

# The live view (docs/viewing.md): Foxglove over WebSocket, RViz on /table/markers.
- include:
    if: $(var viewer)
    file: $(dirname)/viewer.launch.yaml
    arg:
    - {name: port, value: $(var viewer_port)}
