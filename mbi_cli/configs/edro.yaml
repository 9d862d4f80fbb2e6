# EdRo arm of Section V-B ("Imitation Learning with Non-Parametric Regression"): three joints
# (base yaw alpha, shoulder delta, elbow phi) imitate an end-effector loop shown by hand.
# Values the paper states are marked (paper); everything else is an assumption of this
# project, marked (assumed): the paper gives no physical parameters of the arm. Every key is
# optional: an omitted key takes the schema's default (for the plant, teacher path and
# episode start the EdRo defaults shown here; system, reference and inverse default to the
# pendulum's, so they are all written out). Override any key with --set dotted.key=value.

system:
  name: edro                        # a name for messages
  Ts: 0.05                          # sampling period, s (paper)
  state_names: [alpha, alpha_dot, delta, delta_dot, phi, phi_dot]   # joint angle and velocity
                                    # of base, shoulder, elbow (paper)
  units: [rad, rad/s, rad, rad/s, rad, rad/s]
  periodic: [false, false, false, false, false, false]   # joints have limits inside
                                    # (-pi, pi): no wrapping, not even for the base (assumed)
  input_names: [u_alpha, u_delta, u_phi]   # motor voltages of base, shoulder, elbow
  input_units: [V, V, V]
  u_low: [-12.0, -12.0, -12.0]      # supply limits, V (assumed: a +-12 V supply; the real
  u_high: [12.0, 12.0, 12.0]        # arm maps a normalised command in [-1, 1] onto it)

plant:
  type: edro                        # simulator: MuJoCo model of the three joints (RK4)
  params:                           # physical parameters (all assumed: plausible values for a
                                    # light educational arm)
    shoulder_height: 0.12           # base (yaw axis origin) to shoulder axis, m
    upper_arm_length: 0.30          # shoulder to elbow, m; points up at the zero pose
    upper_arm_mass: 0.40            # kg, a uniform rod
    upper_arm_radius: 0.02          # capsule radius for contacts (and axial inertia), m
    forearm_length: 0.25            # elbow to end effector, m; horizontal at the zero pose
    forearm_mass: 0.25              # kg, a uniform rod
    forearm_radius: 0.015           # capsule radius, m
    base_inertia: 5.0e-3            # rotating base about the yaw axis, kg m^2 (the arm's own
                                    # pose-dependent inertia is added by the simulator)
    gear_ratio: 100.0               # gearbox ratio N, all three joints
    R: 2.2                          # motor resistance, ohm
    K: 0.0115                       # motor torque constant, N m/A: the joint gets
                                    # N K / R = 0.523 N m/V and back-EMF damping
                                    # N^2 K^2 / R = 0.601 N m s/rad (no-load speed 10.4 rad/s
                                    # at 12 V)
    rotor_inertia: 1.0e-6           # kg m^2, seen at the joint as N^2 J_r = 0.01 kg m^2
    friction: 1.0e-3                # viscous joint friction, N m s/rad
    g: 9.81                         # gravitational acceleration, m/s^2
  substeps: 10                      # RK4 steps per Ts (5 ms; ~1e-7 rad error over 2 s against
                                    # an independent model)
  sensor:                           # the real arm reads encoders and differences them (assumed
                                    # resolution unknown): velocities are always
                                    # (angle_t - angle_t-1) / Ts of the measured angles
    encoder_counts: null            # counts per joint revolution to quantise the angles (e.g.
                                    # 4096); null = off (assumed)
    noise_std: null                 # std of additive Gaussian noise on alpha, delta, phi, rad,
                                    # e.g. [0.001, 0.001, 0.001]; null = none
    velocity: difference            # the only one the arm has (no tachometer)
    delay_samples: 0                # measurement delay, periods: the state seen at step t is
                                    # that of step t - delay (a rig's link: typically 1); 0 = off.
                                    # inverse.delay: auto estimates and compensates it
    velocity_filter_s: null         # time constant of a first-order low-pass on the differenced
                                    # velocities, s; null = raw differences
  joint_limits:                     # joint ranges, rad (assumed); demonstrations must stay
                                    # inside them
    alpha: [-2.5, 2.5]              # base yaw
    delta: [-1.5, 1.5]              # shoulder: +-86 degrees from upright
    phi: [-2.5, 1.3]                # elbow: -pi/2 is stretched straight, +pi/2 folded back
  joint_stops: true                 # the simulated joints stop at the limits (assumed)
  obstacles: []                     # none here; see configs/edro-obstacle.yaml

teacher:                            # simulated kinesthetic teacher: a hand moves the end
                                    # effector, motors passive, joint angles by inverse
                                    # kinematics, states through the sensor model (assumed)
  duration_s: 10.0                  # one demonstration of ~10 s: 200 transitions at Ts (paper)
  seed: 0                           # seed of the sensor noise (if on)
  path:
    kind: tilted_loop               # which path the hand follows: tilted_loop | circle
    loops: 3.0                      # times around the path in duration_s (paper: about three)
    ramp_s: 0.5                     # the hand starts at rest and speeds up over 0.5 s, then
                                    # keeps going; the demo ends back at the start point
    elbow: up                       # inverse-kinematics branch: elbow above the shoulder-tip
                                    # line (the zero pose is of this kind)
    tilted_loop:                    # ellipse in a tilted plane (assumed geometry)
      center: [0.28, 0.0, 0.30]     # m; the arm faces +x at alpha = 0, z is up
      radii: [0.12, 0.10]           # semi-axes, m: sideways (y), forward-up
      tilt_deg: 30.0                # forward axis tilted 30 degrees above horizontal
    circle:                         # horizontal circle (assumed geometry)
      center: [0.30, 0.0, 0.25]     # m
      radius: 0.08                  # m

reference:                          # reference model R: LLR over demonstrated (s_t -> s_t+1)
  k: 15                             # nearest neighbours, over the ~200 samples (paper)
  weights: [1.0, 0.5, 1.0, 0.5, 1.0, 0.5]   # L1 metric weights over the state (assumed:
                                    # angles span ~0.4-1 rad, velocities ~+-1.2 rad/s; the
                                    # velocities are weighed half)
  guard: true                       # no extrapolation: the motion stays within the
                                    # demonstrations (paper, Section V-B)
  ridge: auto                       # relative ridge on the local slopes, chosen from the
                                    # demonstrations: perturbed rollouts of the reference
                                    # (mbi_cli/imitation/choose.py); fit-reference prints the
                                    # candidates and their scores, the file keeps them. A
                                    # number here overrides it.
                                    # Here: 0.03 (1e-12 scores 0.42: the loop's
                                    # field leaves the path. Closed loop, seeds 0-4 (run and
                                    # bootstrap): last episode passes 3/5, 20 of 50 episodes, at
                                    # 1e-12; 5/5 and 37-44 of 50 at each of 1e-3 ... 0.1).
  rcond: 1.0e-6                     # dependence tolerance of the local fit (numerics only)
  preprocess:                       # demonstration conditioning before the fit (see
                                    # mbi_cli/imitation/preprocess.py)
    mode: auto                      # the default: the teacher's states are exact and each
                                    # velocity a difference of its angle, which auto finds and
                                    # keeps as recorded (the reference is the one off gives)

inverse:                            # inverse model P^-1: online LLR ([s_t, s_t+1 - s_t] -> u_t)
  k: 40                             # nearest neighbours (paper)
  n_max: 1000                       # memory size, samples (paper)
  gamma: 0.95                       # relevance forgetting factor (paper)
  weights: [1.0, 0.5, 1.0, 0.5, 1.0, 0.5, 5.0, 1.0, 5.0, 1.0, 5.0, 1.0]
                                    # L1 weights over [state (6), state change (6)] (assumed:
                                    # state as in reference; one period's angle change is
                                    # ~0.05 rad, weighed 5, a volt changes the velocity by
                                    # ~0.75 rad/s within one period, weighed 1)
  adjust: true                      # sample adjustment of Section III-B (paper)
  guard: true                       # no extrapolation of the inverse model either: the input
                                    # stays within what was learned near the query (assumed;
                                    # against an obstacle it halves the contact force)
  ridge: 1.0e-12                    # relative ridge on the local slopes (numerics only)
  rcond: 1.0e-6                     # dependence tolerance of the local fit (numerics only)
  replace: relevance                # memory management: drop the least relevant (paper) | oldest
                                    # | adaptive (the paper's, oldest-first for n_max
                                    # evictions after a change it notices; README "Real rigs")
  bootstrap:                        # inputs while the memory is too small for LLR (assumed; the
                                    # paper starts from an empty memory and does not say)
    rule: random                    # uniform random voltages within [u_low, u_high]
    steps: null                     # number of bootstrap steps; null = inverse.k (40 = 2 s)
    seed: 0                         # seed of the random inputs
    amplitude: 0.25                 # random voltages within +-3 V: the full +-12 V slams the arm
                                    # into its stops (assumed)
  delay: auto                       # measurement delay, periods: each transition is learned
                                    # with the input that caused it, and the controller acts on
                                    # the current state predicted by a forward model. auto:
                                    # estimated from the bootstrap (random inputs) and reported;
                                    # 0 = the paper's step. Tilted loop, sensor 1 / 2 samples
                                    # late, seeds 8-12: last episode passes 5/5 / 5/5 (with 0,
                                    # delay 1, seeds 0-2: 1/3). README "Real rigs"
  delay_max: 2                      # the largest delay auto considers (a serial link: 1)
  forward: linear                   # forward model under a delay: linear (one affine map of
                                    # [state, angles as sin/cos, input]) | llr (local)
  state_filter: auto                # per state, gain of a measurement over the predicted state
                                    # (1 = as measured); null = off; auto: on where the
                                    # reference found noise in its demos
  stall_steps: 0                    # push a command that moves nothing harder; 0 = off
  stuck_s: auto                     # s a state outside the demonstrated range may stay put while
                                    # the reference asks it to move before random inputs free it
                                    # (a joint fallen onto its stop, held by friction); auto:
                                    # 0.3 in episodes the plant could not reset (a link), off
                                    # where it did; null = never. README "Real rigs"

episode:                            # one imitation episode (assumed)
  duration_s: 10.0                  # s: as long as the demonstration (three loops)
  initial:
    kind: demo_start                # start at rest at the first demonstrated joint angles
                                    # (the path's start point) | state (the state below) |
                                    # box | list
    state: null                     # [alpha, alpha_dot, delta, delta_dot, phi, phi_dot] for
                                    # kind: state
    spread: null                    # half-widths of a uniform offset per state; null = none

run:
  episodes: 10                      # episodes of Algorithm 3; the inverse memory carries over
  seed: 0                           # seed of the initial states and bootstrap inputs

tracking:                           # the time-indexed PD tracker, the baseline of
                                    # `mbi imitate --controller tracking` (assumed): tuned for
                                    # free-space tracking of the tilted loop by a grid search
                                    # (kp 20-160, kd 0.5-5): kp 40, kd 2 gave the smallest
                                    # end-effector path error (12.8 mm mean, 21 mm p95); larger
                                    # gains saturate and oscillate at Ts = 0.05 s
  kp: [40.0, 40.0, 40.0]            # V/rad, per joint (base, shoulder, elbow)
  kd: [2.0, 2.0, 2.0]               # V s/rad, per joint
