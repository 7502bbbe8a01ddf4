"""The debug shell: a line protocol on a Unix socket (protocol.py), the service side
(server.py, commands.py, render.py) and `grip shell`'s side (client.py). No drivers."""
