"""pNavXY MOOS app (see README.md beside this file)."""
