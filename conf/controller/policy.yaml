# A trained SAC policy, its mean action: task=evaluate controller=policy checkpoint=PATH
name: policy
