# safefall's configuration. Every key is defined, with its default and meaning, in
# safefall/config.py (structured configs); this file only composes the groups.
defaults:
  - base_config
  - env: fall               # fall | gym
  - direction: forward      # forward | backward | left | right | any
  - controller: locked      # locked | freed | policy (evaluation)
  - task: train             # train | evaluate | generalise | noise | summarise | render
  - optional preset: null   # thesis | fast
  - optional preset_direction: ${preset}_${direction}  # e.g. fast_forward: a preset's per-direction part
  - optional env_agent: ${env}  # e.g. gym: the agent an environment kind trains best with
  - _self_

hydra:
  run:
    dir: outputs/${task.name}/${direction.name}-seed${seed}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${task.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [hydra.launcher.n_jobs, wandb.mode, train.progress]
