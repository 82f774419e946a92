"""`python -m flatten.export`: the entry point in flatten/cli/export.py."""

from flatten.cli.export import command

if __name__ == "__main__":
    command()
