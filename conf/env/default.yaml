# The insertion task: rates, geometry, contact parameters, shelf and start-state randomisation.
# The physics is the contact model that holds (docs/physics.md): polyhedral book and neighbour hulls, a stiff book
# contact spring, a force-limited servo, 240 Hz. The earlier, softer model is env=soft (conf/env/soft.yaml).
num_envs: 16               # scenes stepped together (one PyBullet client each)
num_workers: 2             # worker processes holding the scenes (0 = all in this process)
physics_hz: 240            # paper: 120 Hz; 240 Hz halves the one-substep "dives" into a neighbour (docs/physics.md)
control_hz: 60             # paper: 60 Hz control (deployment evaluation: 20)
episode_s: 10.0            # paper: 10 s timeout
clearance_mm: 3.0          # total lateral clearance of the target slot (slot width - book thickness)
perturbation_scale: 1.0    # multiplies the broad training range below (sweeps: 0, 0.5, 1.0, 1.5)
curriculum_stage: broad    # narrow | broad (the training issue switches it mid-run)
neighbours: static         # static (the paper) | dynamic (movable neighbour books)
visuals: false             # load the robot's visual meshes (rendering only; ~60 MB per scene in PyBullet)
solver_iterations: 15      # PyBullet numSolverIterations (per 240 Hz substep: 60 per 1/60 s against the soft model's 100)

contact:                   # contact model and its measurement (bookrl/sim/contacts.py, experiments/contact_fidelity/notes.md)
  metrics: true            # book overlap + shelf force after every substep (evaluation); training measures it only when
                           # the verdict (success.max_overlap_mm) or the reward (reward.overlap_per_mm) needs it
  erp: 0.2                 # PyBullet erp (non-contact constraints); pybullet's default
  contact_erp: 0.08        # PyBullet contactERP: share of a multibody contact's depth corrected per step (default)
  solver_residual_threshold: 1.0e-7   # PyBullet default
  engine: {}               # further setPhysicsEngineParameter keywords: +env.contact.engine.contactSlop=0.0
  static_maximal: true     # shelf and static neighbours as rigid (maximal-coordinate) bodies: identical physics, faster
  dynamic_maximal: false   # movable neighbours (env.neighbours=dynamic) as rigid bodies (~1.6x env rate) instead of one-link multibodies; NOT the same outcomes (docs/performance.md)
  book_shape: box          # box (exact, box-box contacts) | hull (convex hull + margin: contacts before touching)
  book_margin_m: 0.001     # hull only: edge rounding and contact margin
  box_contacts: sat_hull   # the book's and the neighbours' boxes (boards stay boxes): box (box-box detector, contacts once penetrating) |
                           # sat_hull (hulls with polyhedral features: face-clipped manifolds incl. points about to touch)
  book_stiffness: 1.0e6    # per-body contact spring of the book, N/m (null = solver ERP); needs book_damping:
  book_damping: 5.0e3      # N s/m; erp ~0.45 per 240 Hz substep, a sag of 0.05 mm at 50 N

book:                      # target book (SPEC: 156 x 236 x 34 mm box)
  depth_m: 0.156           # along the insertion axis
  height_m: 0.236
  thickness_m: 0.034       # along the grasp axis
  mass_kg: 0.65            # a 236 mm hardcover of this size weighs 0.5-0.8 kg
  lateral_friction: 0.6    # paper cover on wood: mu ~0.5-0.7 (PyBullet multiplies the two bodies' mu)
  spinning_friction: 0.0
  randomize: false         # true: every condition draws its book from the ranges below (banks: books_3mm)
  # Books the gripper can hold: a drawn book whose weight turns it about the grasp harder than this is drawn again
  # (gravity torque about the fingers / the book's friction coefficient, N m; null = every book of the ranges).
  # A parallel gripper holds a book by its rear edge through pad friction, and a heavy, slippery book with its
  # centre far ahead of the fingers slips out at rest (experiments/grasp/grasp_hold.py; experiments/grasp/results/grasp_hold.md).
  max_hold_torque_per_mu_nm: null
  ranges:                  # uniform per condition; common hardcovers (trade 8.25-9.5 in tall, 5.5-6.75 in wide)
    depth_m: [0.140, 0.175]      # cover width = insertion axis
    height_m: [0.200, 0.260]     # inside the neighbours' 200-300 mm
    thickness_m: [0.020, 0.050]  # the Panda's hand opens 80 mm, the xArm gripper 85 mm
    density_kg_m3: [450.0, 800.0]  # mass = density x volume (the default book: 520 kg/m3)
    lateral_friction: [0.4, 0.8]   # matte to glossy covers on wood

shelf:
  slot_depth_m: 0.200      # mouth to back board (SPEC)
  mouth_x_m: 0.62          # world x of the shelf mouth (robot base at the origin)
  board_top_z_m: 0.60      # world z of the base-board top (Panda: horizontal tool reachable without wrist flip)
  num_locations: 10        # possible insertion gaps in the row
  lateral_friction: 0.6    # shelf boards and neighbour books
  neighbour_thickness_m: [0.018, 0.040]
  neighbour_height_m: [0.200, 0.300]
  neighbour_recess_m: [0.0, 0.015]   # neighbour front face behind the mouth
  other_gap_m: [0.0, 0.010]          # gaps between neighbours that are not the target
  neighbour_mass_kg: 0.6             # dynamic neighbours only
  movable_per_side: null             # dynamic neighbours: only this many books each side of the slot move, the rest are
                                     # fixed (null: every book of the row moves; experiments/deployment/results/movable_window.md)
  wall_gap_m: 0.002                  # row end to side wall
  spine_radius_m: 0.004              # rounded spine edge of the neighbours at the slot side (hardcover spines)
  # Boards and side walls (bookrl/sim/shelf_bodies.py); their depth along x is the slot depth.
  board_width_m: 0.80                # base and back boards, along the row (y), centred on the robot
  base_board_thickness_m: 0.12       # below the base-board top
  base_board_overhang_m: 0.02        # base board beyond the slot at the mouth and at the back (under the back board)
  back_board_thickness_m: 0.02       # along x, behind the slot
  back_board_height_m: 0.40          # above the base-board top
  wall_thickness_m: 0.02             # side walls, outside their inner faces at the row ends (wall_gap_m)
  wall_height_m: 0.36                # above the base-board top
  # The floor (a static slab under shelf and robot) that catches what falls off the shelf: without it a
  # knocked-off neighbour fell for the whole episode (displacements of tens of metres). Its top is the plane the
  # robot base stands on (z = 0; base-board bottom at 0.60 - 0.12 = 0.48 m); the floor-robot pair is filtered out.
  floor_z_m: 0.0

grasp:
  rear_face_behind_tcp_m: 0.020  # book rear face 20 mm behind the TCP: fingertips (TCP + 11 mm) stay outside a 37 mm slot
  finger_lateral_friction: 1.0   # rubber-like pads (pybullet_data value)
  # Spinning friction at the finger pads decides in-hand rotation about the grasp axis (pitch):
  # the URDF's 0.1 makes it practically impossible, 0.005-0.02 lets contact rotate the book.
  finger_spinning_friction: 0.01
  hover_m: 0.002                 # book bottom held this far above the base board while grasped
  finger_coupling_max_force_n: 1000.0  # gear coupling of the two fingers (a non-back-drivable drive)
  finger_coupling_erp: 0.2       # error reduction of that gear constraint per step
  finger_position_gain: 0.05     # PyBullet POSITION_CONTROL gain of the fingers opening and closing (release script)
  pad_stiffness: null            # finger-pad contact spring, N/m (null = the URDF's: Panda 30000 N/m, 1000 N s/m)
  pad_damping: null              # N s/m
  # Beyond the paper: the grasp settles for this long before the episode starts (arm held at the start joints,
  # fingers squeezing), so the episode starts with the book at rest in the hand, as on the hardware, and
  # book_pose=from_tcp records the settled grasp. 0 = the episode starts with the fingers just touching the book
  # and the squeeze begins with its first step (every published figure). experiments/deployment/results/settle.md
  settle_s: 0.0

start:
  standoff_m: 0.030        # leading face this far before the mouth (SPEC: about 30 mm)

# Broad training range (scale 1.0). Uniform in [-v, v] per condition; the narrow stage multiplies by narrow_factor.
perturbation:
  depth_m: 0.005
  lateral_m: 0.004
  vertical_m: 0.003
  yaw_deg: 3.0
  pitch_deg: 2.0
  roll_deg: 0.6
  grasp_depth_m: 0.004     # book offset along the approach axis in the hand
  grasp_vertical_m: 0.004  # book offset along the hand's vertical axis
  grasp_pitch_deg: 2.0     # book rotated in the hand about the grasp axis
  joint_rad: 0.005         # joint-space noise added after the start-pose IK
  # Slot pose as perceived by the robot (the handoff's vision estimate) vs the true gap: the controller
  # and the observation work in the perceived slot frame; success is judged in the true one.
  slot_lateral_m: 0.004
  slot_yaw_deg: 1.0
narrow_factor: 0.4

observation:               # what the observation and the nominal controller see (bookrl/task/book_pose.py)
  # Book pose: true = the simulator's. from_tcp = the paper's hardware: the measured TCP pose composed with
  # the TCP-to-book transform recorded at reset, so in-hand slip is invisible; after release (phases 0.5, 1;
  # no book measurement) frozen in the world where it was last reconstructed while grasped (the hand retreats
  # and pushes but does not carry the book). Success, failure and reward use the true pose either way.
  # A policy trained with one is evaluated with the same (checkpoint check; policy_meta.json carries it).
  book_pose: true          # true | from_tcp

control:
  # one unit of action per control step (SPEC): x, y, z (m), yaw, pitch (deg)
  unit_m: [0.002, 0.001, 0.0015]
  unit_deg: [0.35, 0.30]
  max_lead_m: 0.006        # commanded TCP may lead the measured TCP by at most this (anti wind-up in contact)
  max_lead_deg: 3.0
  ik_damping: 0.02         # damped least squares lambda of the per-step IK
  start_ik_damping: 0.01   # lambda of the start-pose IK (bookrl/task/start_pose.py)
  position_gain: 0.3       # PyBullet POSITION_CONTROL gain of the arm joints
  forward_gate: false      # beyond the paper: while grasped and short of the mouth, the fused forward step may not
                           # exceed the nominal's until the book is aligned (bookrl.control.fusion.gate_forward)
  release_floor: false     # beyond the paper: the release signal acts only once the perceived leading face is at the
                           # nominal's release depth (nominal.release_depth_m): the policy may delay the release, not
                           # advance it (bookrl.control.pipeline; false = the paper's fusion, a_g may release anywhere).
                           # A deployment rule: it costs the Panda fixed-neighbour policy 2.4 points (release_floor.md)
  stuck_release:           # beyond the paper: release a grasped book that is pushed but no longer advances
    # (bookrl/control/stuck.py; false = the paper's release alone). On contact that holds, a push that gets no
    # further is held there, and a policy trained on the soft model withholds the release: 61 of its 79 failures
    # were stalls on 200 conditions; with the rule it seats 89.5 % (docs/physics.md).
    enabled: true
    window_s: 1.0          # over the last 1 s of control steps ...
    min_push_m: 0.003      # ... the fused forward command added up to >= 3 mm ...
    progress_ratio: 0.2    # ... and the perceived leading face advanced by less than a fifth of it ...
    min_depth_m: 0.100     # ... with that face >= 100 mm deep (a release above 90 mm is insufficient_depth)
  release_ceiling:         # beyond the paper: a grasped book is released at the latest when the fingertips (the
    # robot's fingertip_ahead_m ahead of the perceived TCP) come within margin_m of the mouth. The fingers are wider than
    # the gap: pushed into the mouth they press on the neighbours' spines (75-155 N in the residual's incomplete
    # seatings) and the open fingers jam there (bookrl/control/pipeline.py; docs/physics.md)
    enabled: true
    margin_m: 0.010
  # beyond the paper: on the release step the commanded TCP target is the measured pose. Pressing a book at the servo's
  # limit, the target leads the arm by up to max_lead_m; when the fingers open, the book stops resisting and the arm
  # lunged into the mouth with open fingers (the residual's incomplete seatings: 11 of 16 seat with it, docs/physics.md)
  release_at_rest: true
  drive:                   # the arm's position servo (PyBullet POSITION_CONTROL at the vendor torque limits)
    gravity_compensation: true    # add gravity torques (inverse dynamics) so a torque cap limits only the task force
    # [Fx, Fy, Fz (N), Mx, My, Mz (N m)] the servo may push with (null = vendor limits, hundreds of newtons at the
    # tool): a Cartesian impedance controller of a real arm pushes with tens of newtons (docs/physics.md)
    wrench_limit: [15.0, 15.0, 15.0, 1.0, 1.0, 1.0]
    torque_floor_nm: 0.5     # added to every joint's cap (friction, arm inertia)
    # false (the paper's simulation): the servo target jumps to the new joints at each control step, and the arm
    # lunges at the start of every step (at 20 Hz, 6 substeps, most of a 1.5 mm step in its first two). true: the
    # target moves linearly over the step's substeps, as the xArm's Servo/velocity layer executes a 20 Hz target
    # (paper, Sec. III-B). No effect on the deployment results (experiments/deployment/results/substep_ramp.md)
    substep_ramp: false
  release:                 # scripted open-retreat-reclose transition (phase 0.5), in control steps at 60 Hz
    open_s: 0.15
    retreat_s: 0.25
    retreat_m: 0.045       # fingertips (TCP + 11 mm) end behind the book's rear face
    close_s: 0.15

fault:
  max_book_speed_mps: 3.0  # faster = penetration explosion
  max_book_distance_m: 0.6 # book centre farther from the slot = flung away
  drop_slip_m: 0.030       # grasped book displaced this far in the hand = grasp lost
  drop_below_m: 0.06       # book centre this far below its seated height = fell off
  topple_upright_max_dot: 0.5  # book upright axis . world up below this (tilted > 60 deg) = toppled

disturbance:               # movable neighbours (env.neighbours=dynamic) judged (bookrl/task/disturbance.py)
  # A neighbour tilted more than this from upright (upright axis . world up < cos 20 deg = 0.94) = toppled. Leaning
  # within the row's gaps stays far below it (<= 10 mm of gap over >= 200 mm of height: < 3 deg); a neighbour whose
  # centre is below the base-board top or off the board's top face = knocked off (geometry, no threshold).
  topple_tilt_deg: 20.0
  # A neighbour displaced farther than this (mm, largest over the episode) = disturbed too. null = no limit: the
  # book may push its neighbours aside to make room, as on a real shelf (first 200 of deploy_xarm7_3mm, nominal:
  # displacement median 2.6 / p90 5.9 mm). A protocol choice: set it to judge stricter.
  max_displacement_mm: null

seat_depth_m: 0.165        # target leading-face depth after seating the default book (success needs >= 144.8 mm);
                           # another book is seated with its rear face at the same place (9 mm inside the mouth)

success:                   # SPEC / paper, for 4 consecutive control updates
  rear_outside_max_m: 0.012
  lead_from_back_max_m: 0.0552
  lateral_tolerance_m: 0.0015
  vertical_max_m: 0.015
  yaw_max_deg: 8.0
  upright_min_dot: 0.85
  hold_updates: 4
  insufficient_depth_release_m: 0.090   # failure label only: released with the leading face less deep than this
  # Beyond the paper, the task's verdict: a success's book sank at most this deep (mm) into a neighbour or a side
  # wall at any step of its episode (deepest lateral overlap, bookrl/sim/contacts.py); deeper = `penetrated`.
  # 0.5 mm: a hardcover's cover gives a few tenths of a millimetre under a hand's push, a rigid neighbour lets
  # nothing through; it is a sixth of the training clearance, and far above what a contact model that holds
  # leaves (docs/physics.md). null: the paper's criteria alone (success_paper is reported either way).
  # Needs contact.metrics.
  max_overlap_mm: 0.5

reward:                    # weights of the named terms in bookrl/task/reward.py
  progress_per_mm: 1.0     # insertion progress, both phases (capped at the seat depth)
  lateral_per_mm: 0.05     # grasped insertion
  lateral_post_per_mm: 0.01  # after release: smaller, contact may push the book sideways
  vertical_per_mm: 0.02
  yaw_per_deg: 0.05
  success_bonus: 100.0
  drop_penalty: 50.0
  action_l2: 0.01          # SPEC: residual L2 coefficient
  slip_per_mm: 0.0         # beyond the paper: per mm the book slides further in the hand while grasped (0: the paper's reward)
  # beyond the paper: per mm the book's deepest overlap with the shelf grows (0: the paper's reward); a policy must not
  # lean on the contact model's give (IndustReal penalises interpenetration likewise)
  overlap_per_mm: 10.0
