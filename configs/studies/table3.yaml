# Table 3: the first training episode of each learning method on each training route: Table 1's runs.
description: "Table 3: the first training episode on each training route (RC, outside lanes, collisions, red lights)"
notebook: table3_first_episode
runs:
  - from: table1
    methods: learners
