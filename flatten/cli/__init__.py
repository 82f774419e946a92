"""The entry points, one module each: `python -m flatten.NAME` runs `flatten.cli.NAME.main`.

- run: one flattening trial per job (Hydra; `-m` sweeps)
- perceive: the perception and a method's decision on one image
- calibrate: hand-eye calibration of a workcell
- bench: the benchmarks (flatten/benchmarks/)
- report: tables and figures from results.json files
- export: recordings (trial.mcap) to LeRobot v3.0 / robomimic datasets
- train: a policy from exported demonstrations
- record: what a recording holds (python -m flatten.record)
The top-level modules of those names (flatten/run.py, ...) only call these, so that
`python -m flatten.run` stays the command. Beside them, the run's parts: run_help (its --help),
trial_pictures (steps.png and trial.mp4), stop (SIGINT and SIGTERM during a trial), sweep (a
sweep's table at its end, a Hydra callback); args: the key=value arguments and --help of the
others.
"""
