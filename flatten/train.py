"""`python -m flatten.train`: the entry point in flatten/cli/train.py."""

from flatten.cli.train import command

if __name__ == "__main__":
    command()
