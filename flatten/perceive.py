"""`python -m flatten.perceive`: the entry point in flatten/cli/perceive.py."""

from flatten.cli.perceive import command

if __name__ == "__main__":
    command()
