# The learned reward function, eqs. (2)-(6): neffer.reward.RewardFunction defaults (docs/learners.md).
defaults:
  - base_reward
  - _self_
