description: "Table 4: generalisation to the unseen test route"
notebook: table4_generalisation
runs:
  - from: table1
    routes: generalise_from
