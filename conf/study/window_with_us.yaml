# @package _global_
# The eq. (4) window includes the reading taken after the US.
reward:
  include_us_reading: true
