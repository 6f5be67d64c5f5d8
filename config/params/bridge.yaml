# Parameters of bridge_node (ROS 2 params file: `--ros-args --params-file config/params/bridge.yaml`).
# The hardware itself (port, calibration, driven rods) is described in config/hardware.yaml.
/**:
  ros__parameters:
    hardware_config: ''       # '' = config/hardware.yaml
    table_config: ''          # '' = config/table.yaml
    port: ''                  # '' = hardware.yaml's serial.port (e.g. /dev/foosball-mcu)
    baud: 0                   # 0 = hardware.yaml's serial.baud
    # driven: [away]          # unset = hardware.yaml's `driven` (all, home, away, away_attack, ...)
    send_rate: 120.0          # Hz: setpoint frames (SET_TARGETS) to the microcontroller
    publish_rate: 120.0       # Hz: /rods/state
    heartbeat_rate: 10.0      # Hz: HEARTBEAT frames, answered by STATUS
    diagnostics_period: 1.0   # s between /diagnostics messages
    target_timeout: 0.25      # s: targets older than this make the rods hold where they are
    hold_timeout: 1.0         # s of holding before the motors are disabled
    reply_timeout: 0.25       # s without any reply before the device counts as not answering
    reconnect_min: 0.1        # s: first retry after a lost link; doubles per failed attempt
    reconnect_max: 2.0        # s: the longest wait between attempts
    firmware_watchdog: 0.5    # s without frames before the firmware disables the motors itself
    home_on_connect: true     # home the driven channels the firmware reports not homed
    homing_timeout: 30.0      # s a homing may take
    use_measured_positions: true  # /rods/state from the firmware's encoders when it reports them
