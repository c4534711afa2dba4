"""Ground-station tools on plain MAVLink: a client (client.py), the vehicle state a ground station keeps and its
JSON snapshot (state.py), the live dashboard (monitor.py), operator commands (commands.py) and the parameter
protocol from the ground (params.py). The `dragon gcs` and `dragon param` commands are thin layers over these."""
