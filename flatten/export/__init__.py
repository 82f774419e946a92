"""Demonstrations for learning, built from the trials' MCAP logs (`python -m flatten.export`,
flatten/cli/export.py): episodes.py reads the recordings into episodes, lerobot.py writes a
LeRobot v3.0 dataset of them, robomimic.py a robomimic HDF5 file. The columns both write are
flatten/dataset_columns.py's."""
