# One table (and figure) across the seeds and directions of a multirun: summary_dir=DIR
name: summarise
