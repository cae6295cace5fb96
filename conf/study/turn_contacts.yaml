# @package _global_
# Pushes during the turn in place count as contacts (sides and back corners then fire).
world:
  turn_contacts: true
