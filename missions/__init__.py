"""Mission files shipped with auvplume (installed as auvplume.missions; see README.md here)."""
from pathlib import Path

MISSIONS_DIR = Path(__file__).resolve().parent
