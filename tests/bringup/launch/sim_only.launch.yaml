launch:
- arg: {name: time_limit}
- arg: {name: topic}
- node:
    pkg: foosball_sim
    exec: sim_node
    name: test_sim
    namespace: foosball_test
    param:
    - from: $(dirname)/test_sim.yaml
    - {name: time_limit, value: $(var time_limit)}
    remap:
    - {from: /game/state, to: $(var topic)}
