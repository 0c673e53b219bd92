"""auvplume: find submerged oil and gas plumes with a Ping360 sonar and a PAH fluorometer.

Subpackages are middleware-free cores (``detection``, ``ping360``, ``survey``, ``probmap``,
``sim``) plus ``moos``, a wire-compatible MOOS (client with pymoos' API, MOOSDB, launcher,
logger, player). The MOOS apps themselves live in ``auvplume.apps``.
"""

__version__ = "0.1.0"
