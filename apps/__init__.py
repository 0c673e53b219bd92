"""The four MOOS apps, each a thin shell over a middleware-free core (installed as auvplume.apps)."""
