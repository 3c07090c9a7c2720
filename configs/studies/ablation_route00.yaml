# The ablation: the paper's SIRL (as specified, with the correctness fixes) on route00 at the long budget, and one
# change at a time from it, each fixed here before any run. The sparse and the dense expert drive the same
# evaluation episodes. Screen with the quick profile's seeds, then at least 5 seeds for the rows that matter.
#   (a) BCF's target entropy, -7 for its 2-d action (here the action is 2-d too); the initial alpha stays SB3's 1.0:
#       BCF's main.py starts its entropy temperature at exp(log_beta = -0.01) = 0.99, the same to 1%
#   (b) the paper's sigma_psi^2 = 0.01 read as a variance: sigma_psi = 0.1
#   (c) the sparse prior in gap mode: a prior only at the query points (every 5 m), none in between (phi = pi)
#   (d) a discount that can see the +20 at the route's end: gamma 0.999 (0.99 over ~2300 steps leaves 1e-9)
#   (e) fusion in action space alone
#   (f) TD3+BC's cloning term alone (its published alpha 2.5 = bc_weight 0.4)
#   (g) epistemic-only uncertainty alone (the spread of the learners' means)
#   (i) sigma_psi in normalised action units (carried into pre-tanh space by tanh's derivative)
#   (h) the combination, fixed from the seed-0 screen (2026-12-20) before any of its runs, by mechanism, not by
#       ranking fused TR: (f) + (g). (f) is the only change whose ensemble drives route00 alone (RC 100% rl-only);
#       (g) is the only one that gives the learners a say (w 0.03) by their agreement rather than by a wider prior,
#       and a wider prior, (b) or (i), cost TR or safety. (a) and (e) leave w below 4e-3, (d) acts on nothing at
#       w 1.5e-4, and (c) removes the prior between query points.
# and, for reference, the four-change variant of the study beyond the paper.
description: "Ablation on route00: the paper's SIRL and one change at a time"
notebook: ablation_route00
parameters:
  eval_episodes: 20      # evaluation episodes per run (the experts drive the same ones)
  rl_only_episodes: 5    # of those, driven again by each run's ensemble alone (mode rl-only)
runs:
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants:
      "paper": {}
      "(a) target entropy -7": {target_entropy: -7.0}
      "(b) sigma_psi 0.1 (variance reading)": {sigma_psi: 0.1}
      "(c) sparse prior in gap mode": {env_config: {mode: gap}}
      "(d) gamma 0.999": {gamma: 0.999}
      "(e) action-space fusion": {fusion_space: action}
      "(f) TD3+BC term": {bc_weight: 0.4}
      "(g) epistemic uncertainty": {rl_uncertainty: epistemic}
      "(i) sigma_psi in action units": {sigma_psi_space: action}
      "(h) TD3+BC term + epistemic uncertainty": {bc_weight: 0.4, rl_uncertainty: epistemic}
      "four changes (reference)": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1}
  - methods: [sparse-expert, dense-expert]
    routes: first
    eval_routes: train
    eval_episodes: {param: eval_episodes}
profiles:
  smoke: {long_steps: 120, parameters: {eval_episodes: 1, rl_only_episodes: 1}}
  quick: {seeds: [0, 1, 2, 3, 4]}
