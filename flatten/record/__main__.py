"""`python -m flatten.record`: the entry point in flatten/cli/record.py."""

from flatten.cli.record import command

if __name__ == "__main__":
    command()
