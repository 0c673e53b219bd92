import sys

from auvplume.cli import main

sys.exit(main())
