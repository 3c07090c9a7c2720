# Fixed from arithmetic before any run, not tuned (why each value: docs/beyond/fusion-space.md).
description: "Beyond the paper: SIRL fused in action space with TD3+BC learners"
notebook: beyond_fusion_space
parameters:
  eval_episodes: 20      # evaluation episodes per run (the sparse expert drives the same ones), as the ablation's
  rl_only_episodes: 3    # of those, driven again by each run's ensemble alone (mode rl-only)
runs:
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants:
      "sirl (paper: pre-tanh fusion)": {}
      "sirl, action-space fusion + TD3+BC, target entropy -6":
        {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0}
      "same, sigma_psi 0.05": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.05}
      "same, sigma_psi 0.1": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1}
  - methods: [sparse-expert]
    routes: first
    eval_routes: train
    eval_episodes: {param: eval_episodes}
profiles:
  smoke: {long_steps: 120, parameters: {eval_episodes: 1}}
