# safefall's configuration. Every key is defined, with its default and meaning, in
# safefall/config.py (structured configs); this file only composes the groups.
defaults:
  - base_config
  - direction: forward      # forward | backward
  - controller: locked      # locked | freed
  - task: evaluate          # evaluate
  - _self_

seed: 0
device: cpu
cases: null                 # YAML/JSON file of falls instead of the nine test cases

hydra:
  run:
    dir: outputs/${task.name}/${direction.name}-${controller.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${task.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
  job:
    chdir: false
