# The quickstart's short SIRL run: Table 1's SIRL run on the first route with the first seed (so it is cached).
description: "Quickstart: one SIRL run"
notebook: quickstart
runs:
  - from: table1
    methods: [sirl]
    routes: first
    seeds: first
