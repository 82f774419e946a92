"""SAPIEN 3 workcell: rigid scene, Panda + finger arm, eye-in-hand camera, Warp cloth."""
