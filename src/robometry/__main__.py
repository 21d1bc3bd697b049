"""``python -m robometry`` runs the command line."""

from robometry.cli import main

main()
