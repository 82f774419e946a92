# PyBullet 3.2.7 (DIRECT mode, TinyRenderer on the CPU): the arm and camera in one world,
# Bullet's mass-spring cloth in a deformable one, coupled by the pinch rule.
name: pybullet
cloth_center_xy: [0.5, 0.0]  # where the flat cloth lies, robot base frame (m)
cloth_rgb: [0.1, 0.25, 0.85]
cloth_every: 2               # arm physics steps (1/480 s) per cloth step (cloth.dt)
visual_lift_m: 0.001         # the rendered cloth sits this far above the soft body's nodes
solver:                      # Bullet's own cloth settings (backends/pybullet/cloth_params.py BulletClothParams); its
                             # physics comes from cloth=... (conf/cloth/) through BulletClothParams.from_spec
  resolution: 25             # nodes a side, 1.46 cm apart (SAPIEN's towel is 40x40). Bullet's cloth costs
                             # 3.9 s of CPU a simulated second at 25x25, 1.6 at 20x20, 0.58 at 15x15; 15x15
                             # runs a 20-drag trial in a third of the time but does not resolve the
                             # operator's flaps and sank a flip's cloth through the table (docs/towel.md,
                             # experiments/speed/README.md)
  spring_damping_stiffness: 0.1
  use_face_contact: true
  use_self_collision: false  # Bullet's self-collision blew the towel up in heavy and folds_heavy
                             # wrinklings in every setting tried (backends/pybullet/cloth_params.py)
  dt: 0.004166666666666667   # 1/240 s: explicit springs with implicit damping are stable while
                             # dt * elastic / damping < 2, i.e. dt < 1/200 s here (1/120 exploded)
  settle_s: 0.3              # s the cloth keeps stepping, at most, after something moved it
  rest_speed: 0.005          # m/s: rms sideways node speed under which it is at rest (floor 1-4 mm/s) ...
  rest_s: 0.025              # ... for this long: then it is frozen before settle_s is up
  still_m: 0.0001            # m: a pinching finger that moved less sideways leaves the cloth frozen
  pinch_gap: 0.002           # ball bottom this close to the table pinches the cloth under it
  pinch_radius: 0.02
crumple:                     # how the simulated operator moves the cloth (step 3)
  grasp_radius_m: 0.012
  drop_height_m: 0.02
scene:                       # backends/pybullet/config.py SceneConfig
  width: 720
  height: 720
  fovy_deg: 60.0
  shadows: true
arm:                         # backends/sim/arm_config.py ArmConfig
  observe_height: 0.6       # m: a 0.69 m wide view, so a cloth that slid stays in it
  move_speed: 0.5            # m/s: free-space moves (approach, return to observe) off the cloth
press:                       # backends/sim/arm_config.py PressDragConfig (defaults: backends/pybullet/config.py PRESS_DEFAULTS)
  press_force: 4.0
  drag_speed: 0.05
  touch_speed: 0.004
