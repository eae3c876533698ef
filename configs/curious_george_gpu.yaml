# jaxrobot experiment curious-george --config configs/curious_george_gpu.yaml
# GPU-sized run: 2048 apartments (one episode of each behaviour in each), 120 s of simulated time.
runs: 2048
batch: 512
time_budget: 120.0
bank_seed: 2000
seed: 0
rollout_mode: scan
plan_every: 4
plan_factor: 1
frontier_view_period: 6.0
views_wanted: 3
max_objects: 10
min_view_pixels: 4
saliency_reps: 20
figures: true
variants: [attention, frontier, attention_no_permanence, attention_fovea]
fovea_hfovs: [0.6, 0.35, 0.2]   # attention_fovea: zoom settings, radians
fovea_width: 32
fovea_height: 24
