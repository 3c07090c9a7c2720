# Beyond the paper: SIRL on the first route at sigma_psi = 0.01 with SAC's target entropy at -2 (the default,
# -dim(A)), -6 and -10, for twice Table 1's budget; the sparse expert's runs of Table 1 on the same episodes.
description: "Beyond the paper: SIRL with lower SAC entropy targets"
notebook: beyond_target_entropy
runs:
  - methods: [sirl]
    routes: first
    budget: 2*steps
    eval_routes: train
    tag_hyper: [target_entropy]
    variants:
      "sirl, target entropy -2": {target_entropy: -2.0}
      "sirl, target entropy -6": {target_entropy: -6.0}
      "sirl, target entropy -10": {target_entropy: -10.0}
  - methods: [sparse-expert]
    routes: first
    eval_routes: train+generalise
profiles:
  smoke: {steps: 60}  # 120 steps per run in the test suite, as the profile's other smoke runs
