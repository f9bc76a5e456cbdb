# The paper's study (Kumar and Bhattacharya, ACC 2025, Section "Results"),
# read by `drake-sparse study`. Schema: drake_sparse.workflows.study.StudyConfig;
# every field can be overridden with --set key=value (e.g. --set duration=20).

# The wing: the paper's Table I (no gravity, undamped).
wing:
  num_bars: 5
  mass: 1.5        # [kg]
  length: 1.0      # [m]
  k1: 10.0         # [N m/rad]
  k2: 1.5          # [N m/rad^3]
  damping: 0.0     # [N m s/rad]

# Regulated output z = [angle_weight q; rate_weight v] (+ control_weight u
# rows when > 0). z = x, as the README explains.
weights:
  angle_weight: 1.0
  rate_weight: 1.0
  control_weight: 0.0

# LPV box: rho_j = q_j^2 in [0, max_angle^2] [rad].
max_angle: 0.5

# The paper's performance level and actuator limits.
gamma0: 0.15
sqrt_gamma_ub: [14.0, 8.0]
norms: [hinf, h2]
models: [lti, lpv]
scheduled: true

reweighting:
  eps: 1.0e-3
  max_iterations: 30
  tol: 1.0e-3
  prune_threshold: 1.0e-3

# SDP solver; default: the project's default (drake_sparse.sparsity.subset_search).
solver: default
certificate_samples: 64

# d(t) = 0.3 wn(t) + sin(0.005 t) on every bar, wn ~ U[-1, 1] held 0.1 s,
# plus a non-zero initial deflection.
disturbance:
  noise_amplitude: 0.3
  noise_period: 0.1
  gust_amplitude: 1.0
  gust_frequency: 0.005
  initial_angles: [0.1]
  initial_rates: [0.0]

duration: 60.0
seed: 0
replays: true

# Actuator failures (docs/failures.md): tolerant designs of every run for
# the modes listed (empty: none; e.g. [passive, reconfigure], minutes of
# CPU on the LPV model) with gamma0_failed = factor x gamma0, and the
# minimal design's run with its worst actuator failing at failure_time.
resilience:
  modes: []
  failures: 1
  gamma0_failed_factor: 2.0
  failure_time: 20.0
  detection_delay: 0.1
  stop_angle: 1.5
