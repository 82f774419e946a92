"""`python -m flatten.calibrate`: the entry point in flatten/cli/calibrate.py."""

from flatten.cli.calibrate import command

if __name__ == "__main__":
    command()
