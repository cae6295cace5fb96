# @package _global_
# The default config (the reference row of the study).
{}
