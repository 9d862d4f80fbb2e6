# Gymnasium's Reacher-v5 (MuJoCo): a two-link planar arm moves from any pose to one target pose,
# imitated from state-only demonstrations. Values that Reacher-v5 fixes are marked (env); the
# others are assumptions of this project, marked (assumed), with the reason. Needs Gymnasium
# with its MuJoCo extra: pip install 'mbi-cli[gym]'. Override any key with --set dotted.key=value.
#
# Reacher-v5: joint0 (shoulder) turns freely, joint1 (elbow) has limits at +-3 rad, links of
# 0.1 m and 0.11 m (to the fingertip), armature 1 and damping 1 per joint, motors of gear 200 on
# normalised commands in [-1, 1]; MuJoCo RK4 at 0.01 s, 2 frames per step (dt = 0.02 s); the
# environment truncates after 50 steps unless max_episode_steps says otherwise. It never
# terminates. Its red target (two slide joints) only scores the env's reward; it is placed at
# the fingertip of the target pose so that the picture agrees with the task.

system:
  name: gym-reacher                 # a name for messages
  Ts: 0.02                          # s (env: its dt; checked against it)
  state_names: [q0, q1, q0_dot, q1_dot]   # shoulder and elbow angles and velocities (env)
  units: [rad, rad, rad/s, rad/s]
  periodic: [true, false, false, false]   # q0 turns freely; q1 stays inside its +-3 rad limits,
                                    # so it never wraps (and must not: the short way across pi
                                    # runs into the limit)
  input_names: [shoulder, elbow]
  input_units: ["", ""]             # normalised motor commands (x 200 by the gear) (env)
  u_low: [-1.0, -1.0]               # (env: the action space; limits must lie within it)
  u_high: [1.0, 1.0]

plant:
  type: gymnasium
  env_id: Reacher-v5                # gymnasium.make("Reacher-v5", **make_kwargs)
  make_kwargs:
    max_episode_steps: 100          # 2 s episodes (the env's own 50 steps = 1 s is too short for
                                    # far starts plus the hold) (assumed)
  observation:                      # observation [cos q0, cos q1, sin q0, sin q1, target x, y,
    q0: {atan2: [2, 0]}             # q0_dot, q1_dot, fingertip - target x, y] (env): angles from
    q1: {atan2: [3, 1]}             # their sine and cosine columns
    q0_dot: {column: 6}
    q1_dot: {column: 7}
  set_state:
    kind: mujoco                    # env.unwrapped.set_state(qpos, qvel)
    qpos: [q0, q1, 0.0955, 0.1577]  # qpos = [q0, q1, target x, target y]: the target at the
                                    # fingertip of teacher.target (0.5, 1.0) rad
    qvel: [q0_dot, q1_dot, 0.0, 0.0]

teacher:                            # scripted demonstrator standing in for the hand (assumed)
  kind: lqr                         # LQR on the env linearised at the target pose (its own step)
  n_demos: 20                       # 20 reaches from random poses: the task covers the whole
                                    # circle of q0, 10 left too many starts without a neighbour
  duration_s: 1.0                   # 50 transitions each (the env's own episode), 1000 in all;
                                    # the slowest reach takes ~0.5 s
  seed: 0                           # seed of the start poses (and the env's resets)
  start:                            # at rest, q0 anywhere, q1 in [-2.5, 2.5] rad
    state: [0.0, 0.0, 0.0, 0.0]
    spread: [3.141592653589793, 2.5, 0.0, 0.0]
  target: [0.5, 1.0, 0.0, 0.0]      # target pose at rest, rad
  q: [1.0, 1.0, 0.0, 0.0]           # LQR weights on the angles (velocities free)
  r: [3.0, 3.0]                     # and the commands: gain 0.5 per rad (0.07 per rad/s),
                                    # saturating far from the target

reference:                          # reference model R: LLR over demonstrated (s_t -> s_t+1)
  k: 10                             # nearest neighbours (as the paper's pendulum)
  weights: [1.0, 1.0, 1.0, 1.0]     # L1 weights over [q0, q1, q0_dot, q1_dot] (assumed: all 1;
                                    # angles span +-pi, the reaches' velocities up to ~16 rad/s)
  guard: false
  ridge: auto                       # relative ridge on the local slopes, chosen from the
                                    # demonstrations: perturbed rollouts of the reference
                                    # (mbi_cli/imitation/choose.py); fit-reference prints the
                                    # candidates and their scores, the file keeps them. A
                                    # number here overrides it.
  rcond: 1.0e-6                     # numerics only
  preprocess:
    mode: auto                      # the default: the demos are exact, auto finds no noise

inverse:                            # inverse model P^-1: online LLR ([s_t, s_t+1 - s_t] -> u_t)
  k: 15                             # nearest neighbours (the paper's)
  n_max: 1000                       # memory size (the paper's)
  gamma: 0.9                        # relevance forgetting factor (the paper's)
  weights: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]   # over [state, state change] (assumed)
  adjust: true                      # sample adjustment of Section III-B (the paper's)
  guard: false
  ridge: 1.0e-12
  rcond: 1.0e-6
  replace: relevance
  bootstrap:                        # inputs while the memory is smaller than k (assumed)
    rule: random                    # uniform random commands within [u_low, u_high]
    steps: null                     # = inverse.k
    seed: 0
    amplitude: 1.0

episode:                            # one imitation episode (assumed)
  duration_s: 2.0                   # s (100 steps = plant.make_kwargs.max_episode_steps)
  initial:
    kind: state                     # learning episodes: at rest, far from the target
    state: [-2.5, -1.0, 0.0, 0.0]
    box:                            # random starts (--set episode.initial.kind=box), at rest as
      q0: [-3.141592653589793, 3.141592653589793]   # the teacher's: q0 anywhere, q1 in
      q1: [-2.5, 2.5]               # [-2.5, 2.5] rad
    spread: null

success:
  kind: bands
  bands:                            # at the target pose: both angles within 0.1 rad of it
    q0: [0.4, 0.6]                  # (assumed)
    q1: [0.9, 1.1]
  hold_s: 0.5                       # over the episode's last 0.5 s (assumed)

run:
  episodes: 10                      # learning episodes; the inverse memory carries over
  seed: 0                           # seed of the initial states and bootstrap inputs
