"""`python -m flatten.report`: the entry point in flatten/cli/report.py."""

from flatten.cli.report import command

if __name__ == "__main__":
    command()
