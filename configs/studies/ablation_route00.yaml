# The ablation on route00: the paper's SIRL and one change at a time, each fixed before any run (why each: the
# ablation section of docs/results.md). A screen: the single changes at seed 0, (b), (f), (g) also at seed 1.
description: "Ablation on route00: the paper's SIRL and one change at a time"
notebook: ablation_route00
parameters:
  eval_episodes: 20      # evaluation episodes per run (the experts drive the same ones)
  rl_only_episodes: 5    # of those, driven again by each run's ensemble alone (mode rl-only)
_sirl: &sirl {methods: [sirl], routes: first, budget: long_steps, eval_routes: train,
              eval_episodes: {param: eval_episodes}}
runs:
  - {<<: *sirl, variants: {"paper": {}}}
  - {<<: *sirl, seeds: [0], variants: {"(a) target entropy -7": {target_entropy: -7.0}}}
  - {<<: *sirl, seeds: [0, 1], variants: {"(b) sigma_psi 0.1 (variance reading)": {sigma_psi: 0.1}}}
  - {<<: *sirl, seeds: [0], variants: {"(c) sparse prior in gap mode": {env_config: {mode: gap}}}}
  - {<<: *sirl, seeds: [0], variants: {"(d) gamma 0.999": {gamma: 0.999}}}
  - {<<: *sirl, seeds: [0], variants: {"(e) action-space fusion": {fusion_space: action}}}
  - {<<: *sirl, seeds: [0, 1], variants: {"(f) TD3+BC term": {bc_weight: 0.4}}}
  - {<<: *sirl, seeds: [0, 1], variants: {"(g) epistemic uncertainty": {rl_uncertainty: epistemic}}}
  - {<<: *sirl, seeds: [0], variants: {"(i) sigma_psi in action units": {sigma_psi_space: action}}}
  - {<<: *sirl, variants: {"(h) TD3+BC term + epistemic uncertainty": {bc_weight: 0.4, rl_uncertainty: epistemic}}}
  - <<: *sirl
    variants: {"four changes (reference)": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1}}
  - methods: [sparse-expert, dense-expert]
    routes: first
    eval_routes: train
    eval_episodes: {param: eval_episodes}
profiles:
  smoke: {long_steps: 120, parameters: {eval_episodes: 1, rl_only_episodes: 1}}
  quick: {seeds: [0, 1, 2, 3, 4]}
