# Each run trains, then drives its evaluation episodes (SIRL: the composite policy); the experts drive the same.
description: "Table 1: driving performance (TR, RC) of every method on route00-03"
notebook: table1_driving_performance
runs:
  - methods: [sirl, sparse-expert, sac, residual, kl, dense-expert]
    routes: train
    budget: steps
    eval_routes: train+generalise
weights: first  # the archive keeps the actor weights of the route00 runs (Table 4, new evaluations)
profiles: {}
