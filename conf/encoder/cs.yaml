# The scaled CS vector of eq. (1) itself: no RD-CNN, no settle (it carries no target side).
defaults:
  - base_encoder
  - _self_

name: cs
