# Table 4: Table 1's models trained on the profile's `generalise_from` routes (and the experts), on `test`.
description: "Table 4: generalisation to the unseen test route"
notebook: table4_generalisation
runs:
  - from: table1
    routes: generalise_from
