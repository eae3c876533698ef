# Default config of `jaxrobot render`: a random-policy episode of an environment, drawn top-down.
env: TMazeSearch        # registered environment (see `jaxrobot envs`)
steps: 200              # maximum steps (the episode may end earlier on success)
seed: 0
out: out/episode.gif    # .gif or .mp4; the last frame is also written as .png beside it
scale: 60               # pixels per metre
fps: 10
overrides: {}           # environment config overrides, e.g. {lidar_max_range: 6.0}
