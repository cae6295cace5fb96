# logger=csv (the default): metrics.csv in the run directory, a row per robot every
# protocol.log_every iterations (neffer.protocol.loggers.CsvLogger).
defaults:
  - base_logger
  - _self_

name: csv
