# Pendulum swing-up of Section V-A ("Imitation Learning with Non-Parametric Regression").
# Values the paper states are marked (paper); the others are assumptions of this project,
# marked (assumed), with the reason. Every key is optional: an omitted key takes the value
# shown here. Override any key on the command line with --set dotted.key=value.

system:
  name: pendulum                    # a name for messages
  Ts: 0.03                          # sampling period, s (paper)
  state_names: [alpha, alpha_dot]   # angle (0 = upright) and angular velocity (paper)
  units: [rad, rad/s]               # unit of each state dimension
  periodic: [true, false]           # alpha lives on the circle [-pi, pi): distances wrap there
  input_names: [u]                  # motor voltage
  input_units: [V]
  u_low: [-3.0]                     # input limits, V (paper: u in [-3, 3] V)
  u_high: [3.0]

plant:
  type: pendulum                    # simulator: the paper's model integrated with RK4
  params:                           # the paper's model parameters (paper)
    J: 1.91e-4                      # moment of inertia, kg m^2
    m: 0.055                        # mass of the off-centre weight, kg
    g: 9.81                         # gravitational acceleration, m/s^2
    l: 0.042                        # axis to centre of mass, m
    b: 3.0e-6                       # viscous friction, N m s/rad (the paper writes kg/s)
    K: 0.0536                       # motor torque constant, N m/A
    R: 9.5                          # motor resistance, ohm
  substeps: 5                       # RK4 steps per Ts (~1e-6 rad error over 5 s)
  sensor:                           # what the plant and the teacher's recording measure (the same
                                    # keys for every plant); every stage off by default
                                    # (assumed: the paper's model has none)
    noise_std: null                 # std of additive Gaussian noise on (alpha rad, alpha_dot rad/s),
                                    # e.g. [0.002, 0.05]; null = none. With velocity: difference
                                    # the angle noise also reaches alpha_dot
    encoder_counts: null            # counts/rev: alpha read as the nearest count (e.g. 1024);
                                    # null = off
    velocity: "true"                # alpha_dot: "true" (a tachometer) | difference (the wrapped
                                    # backward difference of the measured angles over one period)
    velocity_filter_s: null         # time constant of a first-order low-pass on the differenced
                                    # velocity, s; null = none
    delay_samples: 0                # measurement delay, sampling periods (1 = one sample late)

teacher:                            # simulated demonstrator standing in for the hand (assumed)
  n_per_direction: 5                # 5 clockwise + 5 counter-clockwise swing-ups (paper)
  duration_s: 2.0                   # 2 s each = 66 transitions at Ts; 10 demos = 660 samples,
                                    # the paper's reference memory size. Durations are seconds
                                    # at any Ts: the sample counts follow it (Ts 0.01: 2000)
  seed: 0                           # seed of the start states (and sensor noise, if on)
  initial:                          # start near hanging down, alpha = pi + U(-a, a)
    alpha_spread: 0.2               # a, rad
    alpha_dot_spread: 0.3           # alpha_dot = U(-v, v), v in rad/s

reference:                          # reference model R: LLR over demonstrated (s_t -> s_t+1)
  k: 10                             # nearest neighbours (paper)
  weights: [1.0, 0.1]               # L1 metric weights over [alpha, alpha_dot] (assumed: scale
                                    # alpha_dot, which spans ~+-25 rad/s, to the range of alpha)
  guard: false                      # extrapolation guard off: measured 0.79-0.82 success from
                                    # random states with it on vs 0.995-1.0 off (assumed)
  ridge: auto                       # relative ridge on the local slopes, chosen from the
                                    # demonstrations: perturbed rollouts of the reference
                                    # (mbi_cli/imitation/choose.py); fit-reference prints the
                                    # candidates and their scores, the file keeps them. A
                                    # number here overrides it.
                                    # Here: 1e-12 (its unregularised field
                                    # stays on the swing-ups; 0.03 and more fail in closed loop).
  rcond: 1.0e-6                     # input directions dependent within this tolerance among the
                                    # neighbours get slope 0 (numerics only)
  preprocess:                       # demonstration conditioning before the fit (assumed; see
                                    # mbi_cli/imitation/preprocess.py): noise estimated per state
                                    # and demo, positions and velocities smoothed together (RTS)
    mode: auto                      # auto | off | explicit. auto (chosen on the success rate it
                                    # is reported with: noise (0.01 rad, 0.2 rad/s) in demos and
                                    # plant, 200 random starts: 0.985-1.000 over 25 teacher seeds,
                                    # 0.04-0.96 off; noise-free demos are found exact and kept as
                                    # recorded, so results equal off's)
    velocity_of: null               # velocity: position pairs; null = each NAME_dot is the
                                    # velocity of NAME (here alpha_dot of alpha)
    noise_std: null                 # explicit: noise std per state (rad, rad/s)
    accel_std: null                 # explicit: acceleration std per period per position, e.g.
                                    # {alpha: 30.0} rad/s^2 (auto estimates ~30 here)
    rest_keep: 3                    # where a noisy demo rests (>= 5 samples, velocities within
                                    # 2 noise std of 0) keep only its first 3 samples; null = all
                                    # (measured, noise as above, seeds 100-104: 0.985-1.0 vs
                                    # 0.735-1.0 with all kept)

inverse:                            # inverse model P^-1: online LLR ([s_t, s_t+1 - s_t] -> u_t)
  k: 15                             # nearest neighbours (paper; at Ts = 0.05 use 10 with
                                    # episode.duration_s 6.67: the first episode then swings up
                                    # for 15 of 15 seeds, 3 of 15 with 15 and 4 s)
  n_max: 1000                       # memory size, samples (paper)
  gamma: 0.9                        # relevance forgetting factor in memory management (paper)
  weights: [1.0, 0.1, 1.0, 0.1]     # L1 weights over [alpha, alpha_dot, d_alpha, d_alpha_dot]
                                    # (assumed: velocities scaled down by 10, as in reference)
  adjust: true                      # sample adjustment of Section III-B (paper)
  guard: false                      # extrapolation guard, off as in reference (assumed)
  ridge: 1.0e-12                    # relative ridge on the local slopes (numerics only)
  rcond: 1.0e-6                     # input directions dependent within this tolerance among the
                                    # neighbours get slope 0 (numerics only)
  replace: relevance                # memory management: drop the least relevant (paper) | oldest
                                    # | adaptive (the paper's, oldest-first for n_max
                                    # evictions after a change it notices; README "Real rigs")
  bootstrap:                        # inputs while the memory is too small for LLR (assumed; the
                                    # paper starts from an empty memory and does not say)
    rule: random                    # uniform random inputs within [u_low, u_high]
    steps: null                     # number of bootstrap steps; null = inverse.k (k_P)
    seed: 0                         # seed of the random inputs
    amplitude: 1.0                  # random inputs over the whole range [u_low, u_high]
  delay: auto                       # measurement delay, periods: each transition is learned
                                    # with the input that caused it, and the controller acts on
                                    # the current state predicted by a forward model. auto:
                                    # estimated from the bootstrap (random inputs) and reported;
                                    # 0 = the paper's step. Sensor 1 / 2 samples late, seeds
                                    # 40-44: first episode up 5/5, 200 random starts 1.000 (with
                                    # 0: 0/5, 0.663 / 0/5, 0.003). README "Real rigs"
  delay_max: 2                      # the largest delay auto considers (a serial link: 1)
  forward: linear                   # forward model under a delay: linear (one affine map of
                                    # [state, angles as sin/cos, input]) | llr (local)
  state_filter: auto                # per state, the gain with which a measurement corrects the
                                    # state predicted from the last filtered one (1 = as
                                    # measured); null = off; auto: on where the reference
                                    # found noise in its demos, each noisy velocity's gain
                                    # chosen online (README "Real rigs")
  stall_steps: 0                    # push a command that moves nothing (dead zone) harder after
                                    # this many unchanged steps; 0 = off (it costs random starts)
  stuck_s: auto                     # s a state outside the demonstrated range may stay put while
                                    # the reference asks it to move before random inputs free it
                                    # (a joint fallen onto its stop, held by friction); auto:
                                    # 0.3 in episodes the plant could not reset (a link), off
                                    # where it did; null = never. README "Real rigs"

episode:                            # one imitation episode (assumed)
  duration_s: 4.0                   # s: swing-up ~1 s, learning in the first episode, then the
                                    # 1 s balance that success requires (assumed); 133 steps at
                                    # Ts 0.03 (at 0.05 s the first episode needs as many steps)
  initial:
    kind: state                     # state: `state` every episode | box: each state named in
                                    # `box` uniform in its range | list | demo_start
    state: [-3.141592653589793, 0.0]   # at rest hanging down (alpha = -pi, = pi on the circle)
    box:                            # ranges for kind: box (random starts), rad and rad/s
      alpha: [-3.141592653589793, 3.141592653589793]
      alpha_dot: [-10.0, 10.0]
    spread: null                    # half-widths of a uniform offset per state; null = none

success:                            # when an episode counts as a success (mbi evaluate)
  kind: bands                       # every state named in `bands` within its band, wrapped,
                                    # at every step of the episode's last hold_s
  bands:
    alpha: [-0.1, 0.1]              # upright: |alpha| <= 0.1 rad (assumed)
  hold_s: 1.0                       # s (assumed)
  goal: none                        # none | terminated: for plants that end an episode at its
                                    # goal (Gymnasium, e.g. MountainCarContinuous-v0); not here
  count_started_in_band: false      # an episode that starts upright and stays learned nothing:
                                    # reported as "start", not counted as a success (true counts)

run:
  episodes: 10                      # episodes of Algorithm 3; the inverse memory carries over
  seed: 0                           # seed of the initial states
