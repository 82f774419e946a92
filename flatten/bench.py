"""`python -m flatten.bench`: the entry point in flatten/cli/bench.py."""

from flatten.cli.bench import command

if __name__ == "__main__":
    command()
