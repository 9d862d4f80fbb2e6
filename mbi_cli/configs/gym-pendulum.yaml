# Gymnasium's Pendulum-v1 swing-up, imitated from state-only demonstrations.
# Values that Pendulum-v1 fixes are marked (env); the others are assumptions of this project,
# marked (assumed), with the reason. Needs Gymnasium: pip install 'mbi-cli[gym]'.
# Override any key on the command line with --set dotted.key=value.
#
# Pendulum-v1: theta = 0 is upright, theta'' = 3 g / (2 l) sin(theta) + 3 u / (m l^2) (g = 10,
# m = l = 1), integrated with semi-implicit Euler at dt = 0.05 s, theta_dot clipped to +-8 rad/s,
# torque u in [-2, 2] N m: gravity (15 sin(theta)) beats the largest torque (6) beyond
# 0.41 rad, so the pendulum cannot be lifted in one go and the teacher pumps energy.

system:
  name: gym-pendulum                # a name for messages
  Ts: 0.05                          # s (env: its dt; checked against it)
  state_names: [theta, theta_dot]   # angle (0 = upright) and angular velocity (env)
  units: [rad, rad/s]
  periodic: [true, false]           # theta lives on the circle [-pi, pi): distances wrap there
  input_names: [torque]
  input_units: [N m]
  u_low: [-2.0]                     # N m (env: the action space; limits must lie within it)
  u_high: [2.0]

plant:
  type: gymnasium
  env_id: Pendulum-v1               # gymnasium.make("Pendulum-v1", **make_kwargs)
  make_kwargs:
    g: 10.0                         # m/s^2 (env: its default)
  observation:                      # observation [cos(theta), sin(theta), theta_dot] (env)
    theta: {atan2: [1, 0]}          # theta = atan2(sin, cos) = atan2(obs[1], obs[0])
    theta_dot: {column: 2}
  set_state:
    kind: unwrapped_state           # classic control: env.unwrapped.state = [theta, theta_dot]
    state: [theta, theta_dot]

teacher:                            # scripted demonstrator standing in for the hand (assumed)
  kind: pendulum_swing_up           # energy pumping at the torque limit, then an LQR near upright
  n_demos: 10                       # 10 swing-ups, alternating the sense of the first push, as
                                    # the paper's 5 + 5
  duration_s: 5.0                   # the slowest swing-up takes ~3.8 s, then >= 1 s balanced;
                                    # 100 transitions each, 1000 in the reference memory
  seed: 0                           # seed of the start offsets (and the env's resets)
  start:                            # near hanging down: theta = pi + U(-0.2, 0.2) (wrapped),
    state: [3.141592653589793, 0.0] # theta_dot = U(-0.3, 0.3)
    spread: [0.2, 0.3]
  target: [0.0, 0.0]                # the LQR holds upright rest
  q: [1.0, 0.1]                     # LQR weights: theta, theta_dot (gain ~[9.8, 2.3])
  r: [0.1]                          # and torque
  switch_angle: 0.5                 # rad: the LQR acts within it of upright
  energy_gain: 10.0                 # N m per (rad/s)^2 of energy error: bang-bang pumping until
                                    # 0.2 (rad/s)^2 from the upright energy

reference:                          # reference model R: LLR over demonstrated (s_t -> s_t+1)
  k: 10                             # nearest neighbours (the paper's)
  weights: [1.0, 0.3]               # L1 weights over [theta, theta_dot] (assumed: theta_dot spans
                                    # +-8 rad/s, scaled to about the range of theta)
  guard: false                      # extrapolation guard off, as the paper's pendulum config
  ridge: auto                       # relative ridge on the local slopes, chosen from the
                                    # demonstrations: perturbed rollouts of the reference
                                    # (mbi_cli/imitation/choose.py); fit-reference prints the
                                    # candidates and their scores, the file keeps them. A
                                    # number here overrides it.
  rcond: 1.0e-6                     # numerics only
  preprocess:
    mode: auto                      # the default: theta_dot is Pendulum-v1's semi-implicit Euler
                                    # step, a difference of theta, which auto finds and keeps as
                                    # recorded (a smoothed one cost 8 of 10 learning episodes)

inverse:                            # inverse model P^-1: online LLR ([s_t, s_t+1 - s_t] -> u_t)
  k: 15                             # nearest neighbours (the paper's)
  n_max: 1000                       # memory size (the paper's)
  gamma: 0.9                        # relevance forgetting factor (the paper's)
  weights: [1.0, 0.3, 1.0, 0.3]     # over [theta, theta_dot, d_theta, d_theta_dot] (assumed: as
                                    # in reference)
  adjust: true                      # sample adjustment of Section III-B (the paper's)
  guard: false
  ridge: 1.0e-12
  rcond: 1.0e-6
  replace: relevance
  bootstrap:                        # inputs while the memory is smaller than k (assumed)
    rule: random                    # uniform random torques within [u_low, u_high]
    steps: null                     # = inverse.k
    seed: 0
    amplitude: 1.0

episode:                            # one imitation episode (assumed)
  duration_s: 8.0                   # s (160 steps, within the env's 200-step limit): a swing-up
                                    # of up to ~4 s, then the 1 s balance that success requires
  initial:
    kind: state                     # learning episodes: at rest hanging down
    state: [-3.141592653589793, 0.0]
    box:                            # random starts (--set episode.initial.kind=box): theta
      theta: [-3.141592653589793, 3.141592653589793]   # anywhere, theta_dot in [-1, 1] rad/s,
      theta_dot: [-1.0, 1.0]        # as Pendulum-v1's own reset draws them (env)
    spread: null

success:
  kind: bands
  bands:
    theta: [-0.1, 0.1]              # upright: |theta| <= 0.1 rad (assumed, as the paper's pendulum)
  hold_s: 1.0                       # over the episode's last 1 s (assumed)
  goal: none                        # terminated: an episode the env terminated (not truncated) is
                                    # a success when it terminated, for envs that end episodes at
                                    # their goal (MountainCarContinuous-v0); Pendulum-v1 never does
  count_started_in_band: false      # an episode that starts upright and stays learned nothing:
                                    # reported as "start", not counted as a success (true counts)

run:
  episodes: 10                      # learning episodes; the inverse memory carries over
  seed: 0                           # seed of the initial states and bootstrap inputs
