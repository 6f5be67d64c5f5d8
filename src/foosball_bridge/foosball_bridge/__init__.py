"""bridge_node: serial link to the table's microcontroller, the wire protocol and an emulator."""
