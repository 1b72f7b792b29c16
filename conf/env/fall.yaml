# The safe-fall environment (every key: safefall/config.py, EnvConfig).
defaults:
  - fall_schema
