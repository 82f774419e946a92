# SAPIEN 3 (PhysX, CPU rendering on lavapipe) + a Warp XPBD cloth.
name: sapien
device: cpu                  # Warp device of the cloth: cpu, cuda or auto
cloth_center_xy: [0.5, 0.0]  # where the flat cloth lies, robot base frame (m)
cloth_rgb: [0.1, 0.25, 0.85]
cloth_every: 10              # arm physics steps (1/500 s) per cloth step
solver:                      # the Warp cloth's own settings (backends/warp_cloth/params.py ClothParams); its
                             # physics comes from cloth=... (conf/cloth/) through ClothParams.from_spec
  resolution: 40
  bending: hinges            # hinges: Peirce's cantilever as cloth.bending_length_m says, with plastic set beyond
                             # cloth.bending_yield_curvature_per_m (docs/towel.md), stepped at 1/2400 s unless
                             # substep_dt is given (HINGE_SUBSTEP_DT); springs: skip-one distance springs (far
                             # too soft at small angles, their wrinkles kept by the solver: the earlier study's)
  substep_dt: null           # s; null: the bending model's own (springs 1/1200 s, hinges 1/2400 s:
                             # experiments/paper-study/cloth_convergence.py)
  dahl_ratio: 4.0            # hinges: Dahl's friction spring over the hinge's stiffness (an engine convention;
                             # with 4 a pushed ruck flattens once released: docs/towel.md)
crumple:                     # how the simulated operator moves the cloth (step 3)
  grasp_radius_m: 0.012
  drop_height_m: 0.02
scene:                       # backends/sapien/config.py SceneConfig
  width: 720
  height: 720
  fovy_deg: 60.0
  shadows: true
arm:                         # backends/sim/arm_config.py ArmConfig
  observe_height: 0.6       # m: a 0.69 m wide view, so a cloth that slid stays in it
  move_speed: 0.25
press:                       # backends/sim/arm_config.py PressDragConfig
  press_force: 4.0
  drag_speed: 0.05
  touch_gap: 0.0003          # m: the descent comes to rest 0.3 mm above the table, inside the towel's
                             # 3 mm pile, and creeps on at 1 mm/s: 0.3 s of creep instead of 1 s, every
                             # 1/50 s of which the cloth is stepped (experiments/speed/README.md)
