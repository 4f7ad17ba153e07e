"""``python -m vision_artic`` runs the command-line interface."""

from vision_artic.cli.main import entry_point

if __name__ == "__main__":
    entry_point()
