# Pre-registration of the safe-SIRL confirmation (2026-12-25), committed before any of its runs: its configuration,
# seeds, episodes, references, statistics and decision rule are fixed here; docs/beyond/safe-sirl-confirm.md says why.
description: "Safe SIRL, confirmed: the final design on new seeds and new episodes, against the sparse expert and its own prior"
notebook: safe_sirl_confirm
parameters:
  eval_episodes: 20          # per run and evaluation route; the references drive the same episodes
  eval_seed_base: 1000000    # episode i of seed s: 1 000 000 + 100 s + i; every table before used 10 000-10 469
  goal_pct: 15.79            # the paper's TR gain over the sparse expert, quoted beside the result, not the rule
  design: "safe sirl (final)"
  references:                # the policies the design is compared with, on the same episodes (label: what it is)
    "sparse-expert": "the paper's sparse expert (the prior the paper fuses with)"
    "own prior": "the sparse expert with the design's three options (flagged queries, light re-query, stop-line hold)"
  rule:                      # read once every run is done; each verdict as stated, whatever it shows
    unit: seed               # a seed's score: the mean over its episodes (pooled: over the four training routes)
    tr: "confirmed where the two-sided 95% Student-t CI of the TR gain over the seeds lies above 0"
    safety: "per count (vehicle, pedestrian, static collisions, red lights; episodes pooled), the exact 95% CI
      of the rate ratio design/reference (conditional binomial, Clopper-Pearson); worse where it lies above 1,
      safer where below, not distinguishable otherwise; a count with no event on either side reads 'no event'
      with its exact upper bound per episode"
    headline: "confirmed where the pooled TR gain over the sparse expert is confirmed and no count is worse,
      against the sparse expert; the own-prior comparison is reported beside it with its own verdicts"
    secondary: "route00-03, test and random: the same statistics route by route, reported, not decisive;
      rliable IQM with stratified bootstrap CIs and the probability of improvement beside every Student-t row"
_final: &final {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1, sigma_psi_hazard: 0.001,
                hazard_keys: {hazard: [1], swerve: [0, 1]},
                env_config: {training_reward: infraction, lane_reward: 0.1, pose_features: true,
                             flagged_interval_m: 1.0, requery_on_light_change: true, stop_line_hold: true}}
_own_prior: &own_prior {env_config: {flagged_interval_m: 1.0, requery_on_light_change: true, stop_line_hold: true}}
_eval: &eval {eval_episodes: {param: eval_episodes}, eval_seed_base: 1000000}
runs:
  - {<<: *eval, methods: [sirl], routes: [route00], budget: long_steps, eval_routes: [route00, test, random],
     variants: {"safe sirl (final)": *final}}
  - {<<: *eval, methods: [sirl], routes: [route01, route02, route03], budget: long_steps, eval_routes: [train, test],
     variants: {"safe sirl (final)": *final}}
  - {<<: *eval, methods: [sparse-expert], routes: [route00], eval_routes: [route00, test, random],
     variants: {"sparse-expert": {}, "own prior": *own_prior}}
  - {<<: *eval, methods: [sparse-expert], routes: [route01, route02, route03], eval_routes: [train, test],
     variants: {"sparse-expert": {}, "own prior": *own_prior}}
profiles:
  smoke: {seeds: [5, 6], long_steps: 120, env_config: {time_limit_s: 6.0}, parameters: {eval_episodes: 1}}
  quick: {seeds: [5, 6, 7, 8, 9]}
  paper: {seeds: [5, 6, 7, 8, 9]}
