"""``python -m terrainctl``."""

from terrainctl.cli import main

main()
