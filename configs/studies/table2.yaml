# Table 2: SIRL on the first route with each sigma_psi of the paper's study (in the agent's normalised action
# units). sigma_psi = 0.01 is SIRL's default, so those runs are Table 1's. The paper says "sigma_psi^2 is
# defined as a hyper-parameter", so its values may be variances: the second group reads them so
# (sigma_psi = sqrt(value); sqrt(0.01) = 0.1 is the first group's 0.1 run).
description: "Table 2: SIRL's RC and TR on route00 for each sigma_psi"
notebook: table2_sigma_study
parameters:
  sigmas: [0.1, 0.05, 0.01, 0.005, 0.001]
runs:
  - methods: [sirl]
    routes: first
    budget: steps
    eval_routes: train+generalise
    sigma_psi: {param: sigmas}
  - methods: [sirl]
    routes: first
    budget: steps
    eval_routes: train+generalise
    sigma_psi: {param: sigmas, read_as: variance}
profiles:
  smoke: {parameters: {sigmas: [0.1, 0.01]}}
