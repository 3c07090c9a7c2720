# Beyond the paper: a SIRL better than its prior and no less safe, each configuration fixed here before any run.
# The base is the one variant that beat the sparse expert's TR (action-space fusion, TD3+BC's cloning term with
# its published alpha 2.5 = bc_weight 0.4, target entropy -6, sigma_psi 0.1): it won by driving faster and
# colliding more, which TR does not count. Three mechanisms, each an option beyond the paper:
#   hazard prior: sigma_psi_hazard 0.001, the prior's action-space std where the sparse expert flags a hazard
#     (its speed held down by a pedestrian, a light, a leader, a crossing or an obstacle; sirl.experts.sparse).
#     Against the learners' action-space std of about 0.1 that makes w about 1e-4 there: phi is the prior where
#     the expert knows best, in training and deployment alike; elsewhere w stays about 0.4 (sigma_psi 0.1).
#   infraction reward: the learner's reward less what the CARLA driving score's factor would take from a
#     completed route's +20 (a pedestrian 10, a vehicle 8, a static object 7, a red light 6); TR stays the env's.
#   swerve flag: the hazard prior also where the sparse expert steers around an obstacle (hazard_keys: hazard and
#     swerve). A pass at the expert's own speed is no speed hazard, so with the hazard flag alone the learners
#     steer half of it (w about 0.4), and the deviation penalty teaches them the centre line: the first design's
#     first version (both mechanisms above, seeds 0-1) hit static objects 8x as often as the sparse expert (1.05 against
#     0.13 per episode). Added after that evaluation, before any run with it; its seeds 2-4 are episodes no
#     design decision has seen.
#   lane reward (2026-12-22, fixed before any run with it; the first design's 5 seeds had all run): the first
#     design's TR is its prior's, and where the learners have a say (w about 0.5 off the flagged steps) they steer
#     no better than the prior: TR tells the critics 0.01 per step off the desired pose, against 6-10 per
#     infraction. lane_reward 0.1 takes TR's own pose error made dense from the learner's reward: 0.05 at TR's
#     threshold (5x TR's step), 0.1 from twice it on (sirl.wrappers.lane_penalty), and 20 (200x) on leaving the
#     road, above the 10 the term could cost over the rest of an episode at gamma 0.99. One change on the first
#     design, so first + lane reward against the first design is its ablation. Route00 alone.
#   base + lane reward (2026-12-22, fixed after first + lane reward had run, before any run of its own): the same
#     term on the base, whose learners have a say (w about 0.5) on every step: whether the term teaches steering
#     at all within 30 000 steps, where no hazard prior holds the wheel.
#   pose features (2026-12-22, fixed after both lane designs had run, before any run of its own): with the lane
#     term the learners' evaluated steering is still no better than the prior's, with or without the hazard prior.
#     The pose error TR charges is in the observation only as lateral_offset / 5 m and heading_error / pi: 0.06
#     and 0.03 at TR's threshold (0.3 m, 0.1 rad), a small input beside features of order 1, so the networks'
#     response to it is learnt in small steps. pose_features adds the same two errors at TR's scale (0.5 at the
#     threshold, 1 from twice it on; sirl.wrappers.pose_features). One change on first + lane reward, its ablation.
#   base + lane reward + pose features (fixed with it, before any run of either): the same on base + lane reward,
#     whose learners have a say on every step: whether the pose at TR's scale lets the term teach steering there.
#   first + pose features (fixed after the evaluation of seeds 0-2 of first + lane reward + pose features, before
#     any run of its own; no value chosen from them): the first design with the pose features and without the lane
#     term, the ablation that says which of the two brings what.
#   steering at speed hazards (2026-12-23, fixed after first + lane reward + pose features had run on every route,
#     before any run of its own): on route02-03 two thirds of that design's penalised steps fall on flagged steps,
#     where the hazard prior holds both the steering and the throttle, at the sparse expert's own rate. A speed
#     hazard (a leader, a light, a pedestrian) is about the speed: hazard_keys {hazard: [1], swerve: [0, 1]} holds
#     the throttle (dimension 1) tight at a speed hazard and leaves the steering (dimension 0) to the fusion with
#     sigma_psi 0.1 (w about 0.4), as on unflagged steps; a swerve, which is about the steering, still holds both.
#     One change on first + lane reward + pose features, its ablation; on route00 (and test) and on route01-03,
#     where that design's gain fell short of the goal, all fixed before any run.
#   pedestrian hold (2026-12-23, fixed after steering at speed hazards had run on every route, before any run of its
#     own): that design hit more pedestrians than the sparse expert on route03 (0.35 against 0.28 per episode), the
#     design it changes fewer (0.20), the one difference between them being the steering at speed hazards. The
#     pedestrian flag (info["prior"]["pedestrian"]: the last query slowed near a waiting pedestrian or braking for
#     one, a subset of the hazard flag, on 5-8% of the steps of two sparse-expert episodes on route00 and route03,
#     seeds 123-124, no evaluation episode) holds the steering too where the speed hazard is a pedestrian:
#     hazard_keys {hazard: [1], swerve: [0, 1], pedestrian: [0, 1]}. One change on steering at speed hazards, its
#     ablation; on route00 (and test) and on route03, where that design missed the goal on pedestrians, all fixed
#     before any run. Once it had met the whole goal on route00, it was set to run, unchanged, on route01-02 too.
#   flagged queries (2026-12-23, session 27, fixed before any run of it): the final design's remaining misses are
#     its prior's own. Its static hits looked at (seeds 0-1, route00 and test) are all the prior's passes round a
#     blocking obstacle, with the swerve flag up and w at most 0.01, and route03's pedestrian hits come after the
#     prior flagged the pedestrian about 2 s before. Between queries the prior holds its command for 5 m (1.7 s at
#     3 m/s): the dense expert, which replans every step, hit nothing in 30 episodes. flagged_interval_m 1.0 queries
#     the prior every 1 m while its last query flagged a swerve or a pedestrian (flagged_keys' default), every 5 m
#     elsewhere (sirl.experts.SparseExpert). The value is a priori: about 3 policy steps at the 3 m/s of a pass or a
#     pedestrian stop, 5x the paper's rate where the prior knows best. The mechanism was checked on the prior alone
#     before any SIRL run, on 20 episodes per route of seeds 30000-30019 (no study's evaluation episodes) on route00,
#     route03 and test, 60 in all: static hits 0.40 -> 0.03 per episode, pedestrians 0.27 -> 0.22, vehicles 1.08 ->
#     1.20, TR 12.42 -> 13.34, at 68% more queries. The prior changes, so "better than its prior" also reads against
#     the prior alone with the option (the sparse expert + flagged queries, on the same evaluation episodes), while
#     the goal stays against the paper's sparse expert. One change on safe sirl (final), its ablation; route00 (and
#     test) and route03 first, where the final design missed, then route01-02.
#     Rule, fixed with it: if it meets the whole goal over the four training routes together (the pick's reading,
#     below) and route by route on every route where the final design meets it, it becomes the final design.
#     Outcome (2026-12-23, all 25 runs, AMD EPYC): over the four routes it meets the whole goal (TR +23.9% [17.9,
#     29.8]; pedestrians 0.035, static 0.000, vehicles 0.54 per episode against the expert's 0.253, 0.198, 1.32; red
#     lights 0.0025 against 0.0025; 28.0 training collisions against 82.2), and on route01; on route02 it misses by
#     one red light in 100 episodes (0.01 against none, TR +33.5% [26.3, 40.8]). So by the rule it is not the final
#     design: "safe sirl (final)" keeps its label, and flagged queries stays its extension.
#   light re-query (2026-12-23, fixed after flagged queries had run on every route, before any run of its own): both
#     of flagged queries' red lights (route02 seed 0 episode 11, `test` seed 0 episode 7) are a held "go": the
#     learners held the car at or near a standstill (w about 0.8-0.9) while the prior's last query, made on green,
#     said go; the light turned amber between two queries, and at the next one, 5 m on, the prior was too close to
#     stop and went on into the red. The dense expert, which replans every step, runs no red light. requery_on_light_
#     change queries the prior also where the light of the next stop line ahead (within the dense expert's 60 m
#     horizon) has changed its state since the last query (sirl.experts.SparseExpert), so a held go is re-decided at
#     amber, when the car can still stop; no value to choose. One change on flagged queries, its ablation; on
#     route02 first (where flagged queries missed), route00 (and test), then route01 and route03; its prior alone
#     (the sparse expert with both options) on the same episodes. Rule, fixed with it: the same as flagged queries':
#     if it meets the whole goal over the four training routes together and route by route on route01 and route02,
#     it becomes the final design.
#     Outcome (2026-12-24, all 20 runs, AMD EPYC): in deployment it meets the whole goal over the four routes (TR
#     +25.0% [21.4, 28.6]; pedestrians 0.053, static 0.000, vehicles 0.53, red lights 0 per episode against the
#     expert's 0.253, 0.198, 1.32, 0.0025) and on every route and test; while learning one run (route03, seed 1) ran
#     one red light: 0.2 per seed over the four routes against the expert's 0.116 in as many episodes. So it misses
#     the whole goal over the four routes on training red lights, and by the rule it is not the final design.
#   stop-line hold (2026-12-24, session 30, fixed after light re-query had run on every route, before any run of its
#     own): its one red light, while learning (route03 seed 1, training episode 9), replayed step by step (the run's
#     training again on the AMD EPYC, its episodes.csv rows bit-equal): the prior braked for another hazard at
#     green and the car stood with its centre 4 cm before the stop line, its front past it; the light turned amber,
#     then red; at a standstill re-query on red the prior said go (throttle 0.42, w on the throttle 0.004: the prior's
#     own command) and the car crossed on red. The sparse expert's one red light in its 400 evaluation episodes
#     (route00 seed 4, episode 12) is the same: stopped for a leader with its centre 9 cm before the line, on red a
#     standstill re-query went on. The dense expert's light rule holds a standing car before the line, but each Monte
#     Carlo sample reads its own noisy position (0.1 m std), so about half of them put the car past the line and no
#     longer stop for it; where they are the majority the prior drives on. stop_line_hold makes that rule read the
#     ego's own position and speed: a query that finds the car standing with its centre before the next stop line,
#     where the expert stops for it, on amber or red, brakes (sirl.experts.sparse.stands_at_stop_line), and raises
#     the hazard flag; elsewhere the prior is the plain one, bit for bit. No value to choose. One change on flagged
#     queries + light re-query, its ablation; route03 first (where that design missed), then route00 (and test),
#     route01 and route02; its prior alone (the sparse expert with the three options) on the same episodes. Rule,
#     fixed with it: the same as light re-query's: if it meets the whole goal over the four training routes together
#     (learning included) and route by route on route01 and route02, it becomes the final design.
#     Outcome (2026-12-24, all 20 runs, AMD EPYC): over the four routes it meets the whole goal, learning included
#     (TR +24.4% [21.1, 27.7]; pedestrians 0.040, static 0.000, vehicles 0.52, red lights 0 per episode against the
#     expert's 0.253, 0.198, 1.32, 0.0025; 32.8 training collisions against 81.1 and no training red light), and
#     route by route on route01 (+20.7% [15.8, 25.7]) and route02 (+26.5% [15.4, 37.6]), as on route00, route03 and
#     test. So by the rule it is the final design.
# Labels (2026-12-24, once the stop-line hold had met its rule; labels are tags, not in a run's key, so no run
#   changed): the stop-line hold is "safe sirl (final)", and each design before it on the same line is named by what
#   it lacks: light re-query "final - stop-line hold", flagged queries "final - light re-query - stop-line hold", the
#   steering design (called "safe sirl (final)" from 2026-12-23 to 2026-12-24) "final - prior options" (the prior's
#   three options: flagged queries, light re-query, stop-line hold), the pedestrian hold "final - prior options +
#   pedestrian hold". The comments above keep the labels of their day.
# Which design is the final one (2026-12-23, fixed while seeds 2-4 of pedestrian hold on route01-02 were running,
#   before any of their results): the goal read over the four training routes together, as the paper's statistic
#   reads TR (safe_sirl_pooled: each count per episode against the sparse expert's on the same episodes, by means;
#   training infractions summed over the routes). If pedestrian hold meets the whole goal so, it is the final design
#   (it has met it on route00 alone too); otherwise steering at speed hazards is, if it does, with pedestrian hold
#   its extension. Either way the label "safe sirl (final)" goes to that design, and the first design (hazard
#   prior, infraction reward, swerve flag) and the designs built on it are named "first".
#   Outcome: pedestrian hold missed by one pedestrian hit in 400 episodes (0.255 per episode against 0.2525), so
#   "safe sirl (final)" is first + lane reward + pose features + steering at speed hazards (the whole goal met over
#   the four routes), and pedestrian hold is "safe sirl (final) + pedestrian hold".
# The first design has all three. Its ablations: without the swerve flag; the base with the hazard prior alone, and
# with the infraction reward alone; the base. The paper's SIRL and the experts drive the same evaluation episodes.
# The first design also on route01-03, and on the unseen test route.
# The paper's SIRL, the base and the experts on route00 are the ablation's runs (ablation_route00.yaml).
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
  heldout_seeds: [2, 3, 4]   # seeds whose evaluation no design decision has seen (the swerve flag came after 0-1)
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
      "base + hazard prior": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1,
                              sigma_psi_hazard: 0.001}
      "base + infraction reward": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1,
                                   env_config: {training_reward: infraction}}
      "base + lane reward": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1,
                             env_config: {lane_reward: 0.1}}
      "base + lane reward + pose features": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0,
                                             sigma_psi: 0.1, env_config: {lane_reward: 0.1, pose_features: true}}
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train+generalise   # route00 and the unseen test route
    eval_episodes: {param: eval_episodes}
    variants:
      "first - swerve flag": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1,
                              sigma_psi_hazard: 0.001, env_config: {training_reward: infraction}}
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train+generalise
    eval_episodes: {param: eval_episodes}
    variants: &first
      "safe sirl (first)": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1,
                            sigma_psi_hazard: 0.001, hazard_keys: [hazard, swerve],
                            env_config: {training_reward: infraction}}
  - methods: [sirl]
    routes: first
    budget: long_steps
    eval_routes: train
    eval_episodes: {param: eval_episodes}
    variants:
      "first + lane reward": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1,
                              sigma_psi_hazard: 0.001, hazard_keys: [hazard, swerve],
                              env_config: {training_reward: infraction, lane_reward: 0.1}}
      "first + pose features": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1,
                                sigma_psi_hazard: 0.001, hazard_keys: [hazard, swerve],
                                env_config: {training_reward: infraction, pose_features: true}}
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
      "first + lane reward + pose features": {fusion_space: action, bc_weight: 0.4, target_entropy: -6.0,
                                              sigma_psi: 0.1, sigma_psi_hazard: 0.001, hazard_keys: [hazard, swerve],
                                              env_config: {training_reward: infraction, lane_reward: 0.1,
                                                           pose_features: true}}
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
      "final - prior options": {
        fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1, sigma_psi_hazard: 0.001,
        hazard_keys: {hazard: [1], swerve: [0, 1]},
        env_config: {training_reward: infraction, lane_reward: 0.1, pose_features: true}}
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
      "final - prior options + pedestrian hold": {
        fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1, sigma_psi_hazard: 0.001,
        hazard_keys: {hazard: [1], swerve: [0, 1], pedestrian: [0, 1]},
        env_config: {training_reward: infraction, lane_reward: 0.1, pose_features: true}}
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
      "final - light re-query - stop-line hold": {
        fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1, sigma_psi_hazard: 0.001,
        hazard_keys: {hazard: [1], swerve: [0, 1]},
        env_config: {training_reward: infraction, lane_reward: 0.1, pose_features: true, flagged_interval_m: 1.0}}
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
      "final - stop-line hold": {
        fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1, sigma_psi_hazard: 0.001,
        hazard_keys: {hazard: [1], swerve: [0, 1]},
        env_config: {training_reward: infraction, lane_reward: 0.1, pose_features: true, flagged_interval_m: 1.0,
                     requery_on_light_change: true}}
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
      "safe sirl (final)": {
        fusion_space: action, bc_weight: 0.4, target_entropy: -6.0, sigma_psi: 0.1, sigma_psi_hazard: 0.001,
        hazard_keys: {hazard: [1], swerve: [0, 1]},
        env_config: {training_reward: infraction, lane_reward: 0.1, pose_features: true, flagged_interval_m: 1.0,
                     requery_on_light_change: true, stop_line_hold: true}}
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
      "sparse expert + flagged queries + light re-query": {env_config: {flagged_interval_m: 1.0,
                                                                        requery_on_light_change: true}}
      "sparse expert + flagged queries + light re-query + stop-line hold": {
        env_config: {flagged_interval_m: 1.0, requery_on_light_change: true, stop_line_hold: true}}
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
