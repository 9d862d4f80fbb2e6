# Gymnasium's MountainCarContinuous-v0 from 10 state-only demonstrations of full throttle
# along the motion (teacher kind pump); every other key from the environment or the defaults.
# The env has no dt: one step is taken as 1 s. Needs Gymnasium: pip install 'mbi-cli[gym]'.
system: {Ts: 1.0, state_names: [position, velocity]}
plant: {type: gymnasium, env_id: MountainCarContinuous-v0}
teacher: {kind: pump, n_demos: 10, duration_s: 300.0, start: {state: [-0.5, 0.0], spread: [0.1, 0.0]}}
episode: {duration_s: 300.0, initial: {kind: state, state: [-0.5, 0.0]}}
success: {goal: terminated}  # the env ends an episode when the car reaches the flag (0.45)
