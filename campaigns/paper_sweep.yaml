# The paper's Fig. 3 mission (mission_configs/paper_fig3.yaml: three unicycles on parallel
# lines, topology 1-2 and 1-3, 20 s) swept over the trigger rule's β and μ for the three
# coordination modes. The mission has no noise and no message loss, so the mission seed alone
# changes nothing; the Monte Carlo dimension is the initial disagreement instead: γ(0) of
# aircraft 2 and 3 drawn around the paper's 2 and 4 m (4 draws, the same for every grid
# point). In periodic mode β and μ have no effect: those runs are the baseline.
# 3 modes × 5 β × 4 μ × 4 draws = 240 runs of ~0.3 s: about 1 min on 2 cores.
#   cpf campaign campaigns/paper_sweep.yaml --out out/paper_sweep
name: paper_sweep
description: >
  Paper Fig. 3 mission: events and final θ spread against β and μ for periodic,
  event-triggered and self-triggered coordination, over 4 draws of the initial disagreement.
mission: ../mission_configs/paper_fig3.yaml
model: unicycle
duration_s: 20
grid:
  coordination.mode: [periodic, event, self]
  coordination.beta: [0.1, 0.2, 0.3333333333333333, 0.5, 0.7]
  coordination.mu_m: [0.0, 0.001, 0.01, 0.05]
random:
  seed: 2024
  samples: 4
  parameters:
    aircraft[1].gamma0_m: {uniform: [1.0, 3.0]}
    aircraft[2].gamma0_m: {uniform: [3.0, 5.0]}
outputs:
  timeseries: false   # summary, events and bands.csv are enough for the report
  plots: false
