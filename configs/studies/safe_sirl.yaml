# Beyond the paper: a SIRL better than its prior and no less safe. Each configuration was fixed here before any
# of its runs; why, its rule and its outcome: docs/beyond/safe-sirl.md (the appendix keeps the notes verbatim).
description: "Beyond the paper: a SIRL better than its prior and no less safe"
notebook: safe_sirl
parameters:
  eval_episodes: 20      # evaluation episodes per run (the experts drive the same ones)
  # The notebook's design (sirl.experiments.studies.safe_sirl_notebook.design checks that each names policies of the
  # study): what it drives, tabulates and contrasts. Each is a parameter of the notebook too, which replaces it.
  # the policies driven on route00 as GIFs (seed 0), and their files under figures/PROFILE; the first is shown in
  # the notebook, the others are files alone (each GIF is about 1 MB, and the executed notebook is committed)
  gif_policies:
    "safe sirl (final)": "safe_sirl_route00.gif"
    "final - prior options": "safe_sirl_steering_route00.gif"
    "safe sirl (first)": "safe_sirl_first_route00.gif"
    "first + lane reward + pose features": "safe_sirl_pose_features_route00.gif"
    "final - prior options + pedestrian hold": "safe_sirl_pedestrian_hold_route00.gif"
    "final - light re-query - stop-line hold": "safe_sirl_flagged_queries_route00.gif"
  route_policies:   # the designs on route01-03 and test (each where it has run)
    - "safe sirl (first)"
    - "first + lane reward + pose features"
    - "final - prior options"
    - "final - prior options + pedestrian hold"
    - "final - light re-query - stop-line hold"
    - "sparse expert + flagged queries"  # its prior alone, on the same episodes
    - "final - stop-line hold"
    - "sparse expert + flagged queries + light re-query"  # its prior alone
    - "safe sirl (final)"
    - "sparse expert + flagged queries + light re-query + stop-line hold"  # its prior alone
  heldout_seeds: [2, 3, 4]   # held out of the swerve flag's one decision (made on 0-1); later designs saw them all
  # the designs driven again on route00 on fresh episodes, beside the sparse expert (needs the models, or their cache):
  # episodes no study drives, for the designs fixed after the first design's evaluation at every seed; fixed before
  # any of them was driven
  fresh_policies:
    - "first + lane reward + pose features"
    - "final - prior options"
    - "final - prior options + pedestrian hold"
    - "final - light re-query - stop-line hold"  # added after its runs, before any of its fresh episodes was driven
    - "final - stop-line hold"  # so too
    - "safe sirl (final)"  # added before any of its runs
  probe_policies:   # the learning policies whose penalised steps are split, beside the sparse expert
    - "safe sirl (first)"
    - "first + lane reward"
    - "first + lane reward + pose features"
    - "final - prior options"
    - "final - prior options + pedestrian hold"
    - "final - light re-query - stop-line hold"
    - "final - stop-line hold"
    - "safe sirl (final)"
    - "base (four changes)"
  own_priors:   # the expert each design's prior drives as, where it is not the sparse expert: the tables' second reference
    "final - light re-query - stop-line hold": "sparse expert + flagged queries"
    "final - stop-line hold": "sparse expert + flagged queries + light re-query"
    "safe sirl (final)": "sparse expert + flagged queries + light re-query + stop-line hold"
  contrasts:   # [mechanism, with, without]: two policies that differ in that mechanism alone (route00)
    - ["hazard prior, on the base", "base + hazard prior", "base (four changes)"]
    - ["hazard prior, beside the infraction reward", "first - swerve flag", "base + infraction reward"]
    - ["infraction reward, on the base", "base + infraction reward", "base (four changes)"]
    - ["infraction reward, beside the hazard prior", "first - swerve flag", "base + hazard prior"]
    - ["swerve flag, beside the other two", "safe sirl (first)", "first - swerve flag"]
    - ["all three, on the base", "safe sirl (first)", "base (four changes)"]
    - ["the base's four changes, on the paper's SIRL", "base (four changes)", "paper"]
    - ["lane reward, beside the other three", "first + lane reward", "safe sirl (first)"]
    - ["lane reward, on the base", "base + lane reward", "base (four changes)"]
    - ["pose features, beside the other four", "first + lane reward + pose features", "first + lane reward"]
    - ["pose features, on base + lane reward", "base + lane reward + pose features", "base + lane reward"]
    - ["lane reward, beside pose features and the other three", "first + lane reward + pose features",
       "first + pose features"]
    - ["pose features, beside the other three", "first + pose features", "safe sirl (first)"]
    - ["steering at speed hazards, beside the other five", "final - prior options",
       "first + lane reward + pose features"]
    - ["pedestrian hold, beside the other six", "final - prior options + pedestrian hold", "final - prior options"]
    # the designs against their prior, paired by seed: the safety verdicts' differences with their CIs
    - ["the first design, on its prior", "safe sirl (first)", "sparse-expert"]
    - ["first + lane reward + pose features, on its prior", "first + lane reward + pose features", "sparse-expert"]
    - ["steering at speed hazards (final - prior options), on its prior", "final - prior options", "sparse-expert"]
    - ["pedestrian hold, on its prior", "final - prior options + pedestrian hold", "sparse-expert"]
    - ["flagged queries, beside the other six", "final - light re-query - stop-line hold", "final - prior options"]
    - ["flagged queries, on the sparse expert alone", "sparse expert + flagged queries", "sparse-expert"]
    - ["flagged queries, on the paper's prior", "final - light re-query - stop-line hold", "sparse-expert"]
    - ["flagged queries, on its own prior alone", "final - light re-query - stop-line hold",
       "sparse expert + flagged queries"]
    - ["light re-query, beside the other seven", "final - stop-line hold", "final - light re-query - stop-line hold"]
    - ["light re-query, on the sparse expert with flagged queries alone",
       "sparse expert + flagged queries + light re-query", "sparse expert + flagged queries"]
    - ["light re-query, on the paper's prior", "final - stop-line hold", "sparse-expert"]
    - ["light re-query, on its own prior alone", "final - stop-line hold",
       "sparse expert + flagged queries + light re-query"]
    - ["stop-line hold, beside the other eight", "safe sirl (final)", "final - stop-line hold"]
    - ["stop-line hold, on the sparse expert with flagged queries and light re-query",
       "sparse expert + flagged queries + light re-query + stop-line hold",
       "sparse expert + flagged queries + light re-query"]
    - ["stop-line hold, on its own prior alone", "safe sirl (final)",
       "sparse expert + flagged queries + light re-query + stop-line hold"]
    # the final design: its prior's three options together, and the whole design, on the paper's prior
    - ["the prior's three options, beside the other six", "safe sirl (final)", "final - prior options"]
    - ["the final design, on the paper's prior", "safe sirl (final)", "sparse-expert"]
runs:
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants:
      "paper": {}
      "base (four changes)": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1}
      "base + hazard prior": {extends: "base (four changes)", sigma_psi_hazard: 0.001}
      "base + infraction reward": {extends: "base (four changes)", env_config: {training_reward: infraction}}
      "base + lane reward": {extends: "base (four changes)", env_config: {lane_reward: 0.1}}
      "base + lane reward + pose features": {extends: "base + lane reward", env_config: {pose_features: true}}
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train+generalise   # route00 and the unseen test route
    eval_episodes: {param: eval_episodes}
    variants:
      "first - swerve flag": {extends: "base + hazard prior", env_config: {training_reward: infraction}}
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train+generalise
    eval_episodes: {param: eval_episodes}
    variants: &first
      "safe sirl (first)": {extends: "first - swerve flag", hazard_keys: [hazard, swerve]}
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants:
      "first + lane reward": {extends: "safe sirl (first)", env_config: {lane_reward: 0.1}}
      "first + pose features": {extends: "safe sirl (first)", env_config: {pose_features: true}}
  - methods: [sirl]
    routes: rest                    # the profile's other training routes (quick: route01-03)
    budget: long_steps
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants: *first
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train+generalise   # route00 and test; the training is the one evaluated on route00 alone before
    eval_episodes: {param: eval_episodes}
    variants: &pose
      "first + lane reward + pose features": {extends: "first + lane reward", env_config: {pose_features: true}}
  - methods: [sirl]
    routes: rest
    budget: long_steps
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants: *pose
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train+generalise   # route00 and test
    eval_episodes: {param: eval_episodes}
    variants: &steer
      "final - prior options": {extends: "first + lane reward + pose features", hazard_keys: {hazard: [1], swerve: [0, 1]}}
  - methods: [sirl]
    routes: rest                    # where the design it changes missed the TR goal: fixed with it, before any run
    budget: long_steps
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants: *steer
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train+generalise   # route00 and test
    eval_episodes: {param: eval_episodes}
    variants: &pedestrian
      "final - prior options + pedestrian hold": {extends: "final - prior options",
                                                  hazard_keys: {hazard: [1], swerve: [0, 1], pedestrian: [0, 1]}}
  - methods: [sirl]
    routes: [route03]               # where the design it changes hit more pedestrians than the sparse expert
    budget: long_steps
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants: *pedestrian
  - methods: [sirl]
    routes: [route01, route02]      # fixed after its route00 and route03 runs, before any of these: the same
    budget: long_steps              # generalisation check as the designs before it
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants: *pedestrian
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train+generalise   # route00 and test
    eval_episodes: {param: eval_episodes}
    variants: &flagged
      "final - light re-query - stop-line hold": {extends: "final - prior options", env_config: {flagged_interval_m: 1.0}}
  - methods: [sirl]
    routes: [route03, route01, route02]   # route03 first (where the steering design missed), then the others
    budget: long_steps
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants: *flagged
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train+generalise   # route00 and test
    eval_episodes: {param: eval_episodes}
    variants: &light
      "final - stop-line hold": {extends: "final - light re-query - stop-line hold", env_config: {requery_on_light_change: true}}
  - methods: [sirl]
    routes: [route02, route01, route03]   # route02 first (where flagged queries missed), then the others
    budget: long_steps
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants: *light
  - methods: [sirl]
    routes: [route03]               # where light re-query ran its red light while learning
    budget: long_steps
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants: &hold
      "safe sirl (final)": {extends: "final - stop-line hold", env_config: {stop_line_hold: true}}
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train+generalise   # route00 and test
    eval_episodes: {param: eval_episodes}
    variants: *hold
  - methods: [sirl]
    routes: [route01, route02]
    budget: long_steps
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants: *hold
  - methods: [sparse-expert]         # the priors of flagged queries and of light re-query and of the stop-line hold alone, on the same episodes
    routes: train
    eval_routes: train+generalise
    eval_episodes: {param: eval_episodes}
    variants:
      "sparse expert + flagged queries": {env_config: {flagged_interval_m: 1.0}}
      "sparse expert + flagged queries + light re-query": {extends: "sparse expert + flagged queries",
                                                           env_config: {requery_on_light_change: true}}
      "sparse expert + flagged queries + light re-query + stop-line hold": {
        extends: "sparse expert + flagged queries + light re-query", env_config: {stop_line_hold: true}}
  - methods: [sparse-expert, dense-expert]
    routes: train
    eval_routes: train
    eval_episodes: {param: eval_episodes}
  - methods: [sparse-expert, dense-expert]
    routes: first
    eval_routes: [test]
    eval_episodes: {param: eval_episodes}
profiles:
  smoke: {long_steps: 120, parameters: {eval_episodes: 1}}
  quick: {seeds: [0, 1, 2, 3, 4]}
