# The scale of the experiments (sirl.experiments.config.Profile). Steps are env steps (10 per simulated second).
#
#   seeds:            training seeds (at least 2, for a confidence interval); evaluation episodes of seed s use
#                     episode seeds 10000 + 100 s + i, and the experts drive the same ones
#   steps:            training budget of every learning run of the paper's tables
#   long_steps:       budget of the longer runs beyond the paper
#   routes:           Table 1's training routes
#   eval_episodes:    evaluation episodes per run and route (the deterministic policy)
#   generalise_from:  Table 4: the models trained on these routes also drive the unseen `test` route
#   env_config:       env config keys for every run (beside route and traffic)
#   hyper:            hyper-parameter overrides for every learning run (on top of configs/methods.yaml)
#   checkpoint_every: [env steps] an interrupted run goes on from its last checkpoint (null: none)
#   caveat:           what the profile's numbers cannot show (null: none), printed with every study run in it
#
# A study (configs/studies/*.yaml) may override any of these for itself, per profile.

smoke:                # what `make test` runs: seconds per notebook, every code path
  seeds: [0, 1]
  steps: 120          # two 60-step training episodes
  long_steps: 2000
  routes: [route00, route01]
  eval_episodes: 1
  generalise_from: [route00]
  env_config: {time_limit_s: 6.0}
  hyper: {learning_starts: 50, net_arch: [64, 64]}  # small networks: the code paths, not the numbers
  checkpoint_every: null
  caveat: "smoke profile: it tests code paths only; its numbers mean nothing (tiny networks, 120 training steps)"

quick:                # the default of `make reproduce`: every table and figure on 2 cores in well under an hour
  seeds: [0, 1, 2]
  steps: 3600         # covers route00's time limit (352 s), so every seed finishes its first episode (Table 3)
  long_steps: 30000
  routes: [route00, route01, route02, route03]
  eval_episodes: 2
  generalise_from: [route00]
  env_config: {}
  hyper: {}
  checkpoint_every: 1000
  caveat: "quick profile: the paper's tables train 3600 env steps a run (about one training episode): SIRL is its prior in them"

paper:                # the paper at this town's scale: 30 000 env steps (10-13 SIRL training episodes on each
  seeds: [0, 1, 2, 3, 4]  # route), 5 seeds, 20 evaluation episodes; tens of core-hours: a grid across sessions
  steps: 30000
  long_steps: 30000
  routes: [route00, route01, route02, route03]
  eval_episodes: 20
  generalise_from: [route00, route01, route02, route03]
  env_config: {}
  hyper: {}
  checkpoint_every: 2000
  caveat: null
