# The live view of a running table: viewer_node serves the game to Foxglove over WebSocket and
# publishes the same scene on /table/markers for RViz (docs/viewing.md).
#
#   foosball launch viewer                       beside any running game or the real table
#   foosball launch sim_match viewer:=true       (every game launch includes this file)
#
# Open Foxglove, "Open connection", ws://127.0.0.1:8765, and import config/foxglove/foosball.json.
launch:
- arg: {name: port, default: '8765', description: "the viewer's WebSocket port (0: a free one)"}
- arg: {name: host, default: 127.0.0.1,
        description: 'address the server binds to; a non-loopback one needs allow_remote'}
- arg: {name: allow_remote, default: 'false',
        description: 'allow binding to a non-loopback address (anyone who reaches it sees the game)'}
- arg: {name: rate, default: '30.0', description: 'scene updates per second (wall time)'}

- node:
    pkg: foosball_viewer
    exec: viewer_node
    name: viewer
    param:
    - {name: port, value: $(var port)}
    - {name: host, value: $(var host)}
    - {name: allow_remote, value: $(var allow_remote)}
    - {name: rate, value: $(var rate)}
