# The hand-designed controller (neffer.designed.DesignedController defaults): the ceiling row of
# every table, run beside each learner when protocol.designed is true. It learns nothing.
defaults:
  - base_designed
  - _self_
