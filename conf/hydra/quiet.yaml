# No output folders or log files in the working directory; logs go to stdout.
defaults:
  - override job_logging: stdout
run:
  dir: .
output_subdir: null
