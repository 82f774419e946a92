"""`python -m flatten.run`: the entry point in flatten/cli/run.py."""

from flatten.cli.run import main

if __name__ == "__main__":
    main()
