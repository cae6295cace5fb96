# The paper's reading (§2.2-2.3; neffer.navigation.Navigation defaults): the map acts wherever
# no US is sensed and learns turn and step; the target's CSs are written on both of their cells
# "for sake of symmetry". The study row paper_literal.
defaults:
  - base_navigation
  - _self_
