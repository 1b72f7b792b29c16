"""safefall's entry point: ``python run.py task=evaluate controller=locked direction=forward``.

Hydra composes ``conf/``; the job itself lives in ``safefall.tasks``.
"""

import hydra
from omegaconf import DictConfig

from safefall.config import register_configs

register_configs()


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> None:
    from safefall.tasks import run_task

    run_task(cfg)


if __name__ == "__main__":
    main()
