# Table 1 (and Figure 5): every method on every training route, every seed, at the profile's budget.
# Each run trains (the learners), then drives evaluation episodes with its deterministic policy (SIRL: the
# composite policy phi); the experts drive the same episodes. The runs on the profile's `generalise_from`
# routes are also driven on the unseen `test` route (Table 4).
description: "Table 1: driving performance (TR, RC) of every method on route00-03"
notebook: table1_driving_performance
runs:
  - methods: [sirl, sparse-expert, sac, residual, kl, dense-expert]
    routes: train
    budget: steps
    eval_routes: train+generalise
# Per-profile overrides of this study, e.g. `quick: {seeds: [0, 1, 2, 3, 4], steps: 7200}`.
profiles: {}
