"""pHelmIvP MOOS app, auvplume's stand-in (see README.md beside this file)."""
