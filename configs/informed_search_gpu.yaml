# informed-search on a GPU: thousands of apartments, both behaviours on the same worlds.
# jaxrobot experiment informed-search --config configs/informed_search_gpu.yaml --out DIR
runs: 2048            # apartments (one episode of each behaviour in each)
batch: 1024           # robots per rollout call (two calls per behaviour)
time_budget: 120.0    # simulated seconds per run under stop: budget (480 steps at dt 0.25 s; the PPO episode)
bank_seed: 1000
seed: 0
rollout_mode: scan    # one jitted lax.scan per call
env_set: []
plan_every_s: 2.0
reactive_period: 4.0
figures: true
search_mode: sequential   # one target at a time (paper); "shared" keeps one set of layers for all three
fusion: true              # successive classification results fused over time (paper)
# the paper's stopping rule: an informed run ends when its search finds no viewpoint, frontier or
# visual-exploration goal left ("until no further viewpoints are found"), capped at max_time; the
# uninformed baseline runs to the cap (per-run times and stop reasons in results.json)
stop: exhausted
max_time: 600.0           # simulated seconds (2400 steps)
budgets: [90.0, 300.0, 600.0]   # budget sweep under the budget rule, results.json["budgets"]
# sensitivity of the recognition stand-in (exact replay; needs the shared mode without fusion):
# jaxrobot experiment informed-search --config configs/informed_search_gpu.yaml --out DIR \
#     --set search_mode=shared --set fusion=false --set sweep=true --set stop=budget --set 'budgets=[]' 
