"""uSimAUV MOOS app, a simulator for missions/sim (see README.md beside this file)."""
