# Test launch: an argument passed down an include, a params file, inline parameters, a remap
# and a namespace, all on sim_node (real time, no agents needed).
launch:
- arg: {name: limit, default: '2.5', description: "sim_node's time_limit"}
- arg: {name: game_topic, default: /test/game_state}
- include:
    file: $(dirname)/sim_only.launch.yaml
    arg:
    - {name: time_limit, value: $(var limit)}
    - {name: topic, value: $(var game_topic)}
