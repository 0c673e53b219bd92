"""iPing360Device MOOS app (see README.md beside this file)."""
