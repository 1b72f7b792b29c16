# Any Gymnasium continuous-control task: python run.py env=gym env.id=Pendulum-v1
defaults:
  - gym_schema
